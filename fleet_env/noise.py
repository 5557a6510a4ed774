"""Counter-based Gaussian noise: reproducible per (key, counter), independent of batch size.

A batched environment must give sub-environment ``b`` exactly the noise a single environment
with the same seed would see, without one generator call per sub-environment in the step's
hot path. Each episode draws a 64-bit ``key`` from its ``np.random.Generator`` at reset; the
noise of a physics substep is then a pure function of ``(key, counter)``: a SplitMix64 hash
(Steele, Lea & Flood 2014) followed by the Box-Muller transform.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_COUNTER_STRIDE = np.uint64(0xD1B54A32D192ED03)
_TO_UNIT = 1.0 / float(1 << 53)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * _MIX1
    x = (x ^ (x >> np.uint64(27))) * _MIX2
    return x ^ (x >> np.uint64(31))


def draw_key(rng: np.random.Generator) -> np.uint64:
    """A fresh 64-bit stream key from an episode's generator."""
    return np.uint64(rng.integers(0, 2**63, dtype=np.int64))


def counter_normals(keys: np.ndarray, counters: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal samples shaped ``keys.shape + shape``, a pure function of the inputs.

    Parameters
    ----------
    keys : (B,) uint64 stream keys, one per sub-environment
    counters : (B,) uint64 counters (e.g. the physics substep index)
    shape : trailing shape of the samples per sub-environment
    """
    size = int(np.prod(shape))
    lanes = np.arange(2 * size, dtype=np.uint64)
    with np.errstate(over="ignore"):
        seed = _splitmix64(keys.astype(np.uint64)) ^ (counters.astype(np.uint64) * _COUNTER_STRIDE)
        bits = _splitmix64(seed[..., None] + lanes)
    uniform = ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * _TO_UNIT   # in (0, 1)
    u1, u2 = uniform[..., :size], uniform[..., size:]
    normal = np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
    return normal.reshape(keys.shape + tuple(shape))
