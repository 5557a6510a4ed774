"""SPEC §7.3 metrics of a batched rollout, per sub-environment, and their 95 % intervals.

Every metric is computed at every control step (0.05 s by default, finer than SPEC's 0.1 s
sampling) for each sub-environment and returned as a (B,) array; :func:`summarize` gives the
mean and the half-width of its Student-t 95 % confidence interval over the B seeds. Windows:
*hold* (t <= t_hold), *moving* (t_hold < t < T_end) and *tail* (t >= T_end); a metric over an
empty window (e.g. the moving window of the static scenario) is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from baselines.evaluation.rollout import Rollout
from fleet_env.control import apply_filter_inverse
from fleet_env.formation import formation_errors, formation_potential

WINDOWS = ("hold", "moving", "tail")
SETTLING_FRACTION = 0.05   # E(t) <= 0.05 L counts as settled (SPEC §7.3 item 4)


def window_masks(rollout: Rollout) -> dict[str, np.ndarray]:
    """Boolean masks over ``rollout.time`` of SPEC §7.3's windows."""
    t, track = rollout.time, rollout.track
    return {"hold": t <= track.moving_start,
            "moving": (t > track.moving_start) & (t < track.moving_end),
            "tail": t >= track.moving_end}


def _rms(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """RMS over the masked times and all followers of (B, T, N) values -> (B,)."""
    if not mask.any():
        return np.full(values.shape[0], np.nan)
    return np.sqrt(np.mean(values[:, mask] ** 2, axis=(1, 2)))


def _max_rise(trace: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Largest one-step increase of (B, T) traces inside the mask -> (B,)."""
    both = mask[1:] & mask[:-1]
    if not both.any():
        return np.full(trace.shape[0], np.nan)
    return np.diff(trace, axis=1)[:, both].max(axis=1)


def settling_time(time: np.ndarray, error: np.ndarray, hold: np.ndarray, side: float
                  ) -> np.ndarray:
    """Last time in the hold window with ``E(t) > 0.05 L`` (B,) [s]; 0 if never, ``inf`` if
    still unsettled at the end of the hold. ``error`` is E(t), (B, T)."""
    above = (error > SETTLING_FRACTION * side) & hold
    last = np.where(above.any(axis=1), time[np.argmax(np.cumsum(above, axis=1), axis=1)], 0.0)
    final = np.flatnonzero(hold)[-1]
    return np.where(above[:, final], np.inf, last)


def lyapunov_traces(rollout: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """``V~(t) = U + sum 1/2 nu^T M_bar nu`` (SPEC §4.1) and ``W(t) = U + sum 1/2 e~^T M_bar e~``
    with ``e~ = nu - J^-1 x_c_dot`` (SPEC §4.3), each (B, T+1) [J], with the robots' true
    ``M_bar`` and U about the leader estimate (what the followers control)."""
    cfg = rollout.config
    nu = rollout.states[..., 3:5]
    inertia = rollout.inertia[:, None]                                   # (B, 1, N, 2)
    potential = formation_potential(rollout.states[..., :2], rollout.estimate_position,
                                    cfg.circumradius, cfg.formation_side, cfg.center_gain,
                                    cfg.agent_gain)
    v_tilde = potential + 0.5 * np.sum(inertia * nu**2, axis=(-2, -1))
    nu_ff = apply_filter_inverse(rollout.states[..., 2], rollout.estimate_velocity[:, :, None],
                                 cfg.robot.offset)
    w = potential + 0.5 * np.sum(inertia * (nu - nu_ff) ** 2, axis=(-2, -1))
    return v_tilde, w


def episode_metrics(rollout: Rollout) -> dict[str, np.ndarray]:
    """SPEC §7.3 items 1-8 for each sub-environment, name -> (B,).

    Errors [m] are about the true leader x_c; effort ``J_tau = sum_i int ||tau_i||^2 dt``
    [N^2 m^2 s]; ``lyapunov_rise_hold`` is max(delta V~) over the hold
    (``..._after_start``: without the first control step), ``w_rise`` max(delta W)
    before the leader's stop at T_end [J]; ``phase_drift`` the rotation rate of the fitted
    polygon in the moving window [rad/min]; NN entries only for policies reporting them.
    """
    cfg, masks = rollout.config, window_masks(rollout)
    p = rollout.states[..., :2]
    leader = rollout.leader_position
    radius_error, spacing_error, shape_error, phase = formation_errors(
        p, leader[None], cfg.circumradius, cfg.formation_side)
    out: dict[str, np.ndarray] = {}
    for name in WINDOWS:
        out[f"radius_rms_{name}"] = _rms(radius_error, masks[name])
        out[f"spacing_rms_{name}"] = _rms(spacing_error, masks[name])
        out[f"shape_rms_{name}"] = _rms(shape_error, masks[name])
    combined = np.sqrt(np.mean(radius_error**2, axis=-1) + np.mean(spacing_error**2, axis=-1))
    out["settling_time"] = settling_time(rollout.time, combined, masks["hold"],
                                         cfg.formation_side)
    moving = masks["moving"]
    if moving.sum() >= 2:
        unwrapped = np.unwrap(phase[:, moving], axis=1)
        slope = np.polyfit(rollout.time[moving], unwrapped.T, 1)[0]
        out["phase_drift"] = 60.0 * slope
    else:
        out["phase_drift"] = np.full(rollout.num_envs, np.nan)
    pair = rollout.metrics["min_pair_distance"].min(axis=(1, 2))
    to_leader = np.linalg.norm(p - leader[None, :, None, :], axis=-1)
    out["min_distance_ff"] = pair
    out["min_distance_fl"] = to_leader.min(axis=(1, 2))
    unsafe = ((rollout.metrics["min_pair_distance"] < cfg.collision_distance)
              | (to_leader < cfg.collision_distance)).any(axis=-1)
    out["unsafe_fraction"] = unsafe.mean(axis=1)
    squared = np.sum(rollout.torques**2, axis=-1)                      # (B, T, N)
    duration = rollout.time[-1]
    out["effort"] = squared.sum(axis=(1, 2)) * cfg.control_dt
    out["peak_torque"] = np.sqrt(squared.max(axis=(1, 2)))
    out["torque_variation"] = (np.abs(np.diff(rollout.torques, axis=1)).sum(axis=(1, 2, 3))
                               / duration)
    limit = cfg.robot.torque_limit
    out["saturation"] = (np.abs(rollout.torques) >= limit * (1 - 1e-12)).mean(axis=(1, 2, 3))
    v_tilde, w = lyapunov_traces(rollout)
    out["lyapunov_rise_hold"] = _max_rise(v_tilde, masks["hold"])
    # the first control interval from rest carries the zero-order-hold error (it shrinks
    # ~600x from 20 Hz to 100 Hz); after it, V~ of C1 must not rise at all
    after_start = masks["hold"] & (np.arange(len(rollout.time)) >= 1)
    out["lyapunov_rise_hold_after_start"] = _max_rise(v_tilde, after_start)
    # W is a Lyapunov function only while x_c_dot is continuous (SPEC §4.3 needs bounded
    # x_c_ddot); the leader stops abruptly at T_end, where e~ jumps by J^-1 x_c_dot.
    out["w_rise"] = _max_rise(w, rollout.time < rollout.track.moving_end)
    diagnostics = rollout.diagnostics
    if "tracking_error" in diagnostics:
        # diagnostics are after each policy step k = 0..T-1: use the step-k windows
        step_moving = moving[:-1]
        out["nn_tracking_rms_moving"] = _rms(diagnostics["tracking_error"], step_moving)
        out["filtered_error_rms"] = np.sqrt(np.mean(diagnostics["filtered_error"] ** 2,
                                                    axis=(1, 2)))
        out["max_output_weight_norm"] = diagnostics["output_weight_norm"].max(axis=(1, 2))
        out["max_hidden_weight_norm"] = diagnostics["hidden_weight_norm"].max(axis=(1, 2))
    return out


@dataclass(frozen=True)
class Interval:
    """Mean over seeds and the half-width of its 95 % Student-t interval; ``count`` finite
    values (e.g. settled runs) out of ``total``."""

    mean: float
    half_width: float
    count: int
    total: int


def summarize(values: np.ndarray, confidence: float = 0.95) -> Interval:
    """Mean and t-interval half-width of the finite entries of ``values`` (B,)."""
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return Interval(float("nan"), float("nan"), 0, values.size)
    if finite.size == 1:
        return Interval(float(finite[0]), float("nan"), 1, values.size)
    scale = stats.t.ppf(0.5 + confidence / 2, finite.size - 1)
    half = scale * finite.std(ddof=1) / np.sqrt(finite.size)
    return Interval(float(finite.mean()), float(half), int(finite.size), values.size)


def format_interval(interval: Interval | None, scale: float = 1.0, decimals: int | str = 2
                    ) -> str:
    """``mean ± half-width`` for a table cell, both times ``scale``; ``decimals`` is a digit
    count or a format spec such as ``".1e"``; ``(k/B)`` when only k of B values were finite;
    an en dash for no value."""
    if interval is None or interval.count == 0:
        return "–"
    spec = decimals if isinstance(decimals, str) else f".{decimals}f"
    text = f"{interval.mean * scale:{spec}}"
    if np.isfinite(interval.half_width):
        text += f" ± {interval.half_width * scale:{spec}}"
    if interval.count < interval.total:
        text += f" ({interval.count}/{interval.total})"
    return text
