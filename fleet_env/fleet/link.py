"""The leader's broadcast to the followers: periodic, delayed, lossy (docs/fleet_management.md).

The leader broadcasts its estimate every ``period`` env steps (at the steps that are multiples
of it); a message sent at step ``s`` arrives ``delay`` steps later, unless it is lost, which
happens to each follower's copy independently with probability ``dropout``. A follower holds
the newest message it received (at a reset, the message of step 0); its observation is built
from that message, with its age. Which copies are lost is a pure function of the env's noise
key, the send step and the follower (counter-based uniforms, :mod:`fleet_env.noise`), so a
batch of envs and a single env with the same seed lose the same messages. The compiled step
(:func:`fleet_env.kernel._receive_messages`) computes the same as :func:`receive_messages`.
"""

from __future__ import annotations

import numpy as np

from fleet_env.noise import _COUNTER_STRIDE, _TO_UNIT, _splitmix64

#: Salt of the loss stream derived from an env's noise key (``fleet_env.kernel.LINK_SALT``).
LINK_SALT = np.uint64(0x6C696E6B5F6C6F73)


def loss_uniforms(keys: np.ndarray, sent: np.ndarray, n: int) -> np.ndarray:
    """(B, n) uniforms in (0, 1) deciding the loss of each follower's copy of the message
    sent at step ``sent`` (B,) in envs with noise ``keys`` (B,) uint64; a copy is lost where
    the uniform is below the dropout probability."""
    with np.errstate(over="ignore"):
        seed = (_splitmix64(keys.astype(np.uint64) ^ LINK_SALT)
                ^ (sent.astype(np.uint64) * _COUNTER_STRIDE))
        bits = _splitmix64(seed[:, None] + np.arange(n, dtype=np.uint64))
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * _TO_UNIT


def receive_messages(held: np.ndarray, steps: np.ndarray, keys: np.ndarray, delay: int,
                     period: int, dropout: float) -> np.ndarray:
    """The messages held (B, N) int64 (their send steps) after the envs reach ``steps`` (B,):
    the message sent at ``steps - delay`` replaces a held older one where it was sent (a
    multiple of ``period``) and not lost."""
    sent = steps - delay
    arriving = (sent >= 0) & (sent % period == 0)
    received = arriving[:, None] & (held < sent[:, None])
    if dropout > 0.0:
        received &= loss_uniforms(keys, np.maximum(sent, 0), held.shape[1]) >= dropout
    return np.where(received, sent[:, None], held)
