"""SPEC §7.3 metrics of recorded episodes, per episode, and their 95 % intervals.

Every metric is computed at every control step (0.05 s by default, finer than SPEC's 0.1 s
sampling) for each episode of a :class:`fleet_env.recording.EpisodeRecord` and returned as a
(B,) array; :func:`summarize` gives the mean and the half-width of its Student-t 95 %
confidence interval over the B seeds. The windows (*hold*, *moving*, *tail*) are the
record's (:meth:`~fleet_env.recording.EpisodeRecord.window`); a metric over an empty window
(e.g. the moving window of the static scenario) is NaN. How each metric is shown (label,
unit, decimals) is :mod:`baselines.evaluation.catalog`.

Fleet management (docs/fleet_management.md): a record whose followers fail or arrive, or
with fleet events, has its SPEC §7.3 errors from the recorded per-follower columns over the
*live* followers (about the leader estimate, the target the kernel builds), its settling time
on the fleet formation error, its safety and effort terms over the live followers, and no
phase drift or Lyapunov rises (NaN: U is defined for a fixed fleet). Every fleet-managed
record adds :func:`fleet_metrics` (formation error, reconfiguration after each event,
broadcast age). A record of a default config is reduced exactly as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from fleet_env.fleet import ARRIVE, FAIL, SWITCH
from fleet_env.formation import formation_errors
from fleet_env.recording import EpisodeRecord

ERROR_WINDOWS = ("hold", "moving", "tail")
SETTLING_FRACTION = 0.05   # E(t) <= 0.05 L counts as settled (SPEC §7.3 item 4)
#: The fleet event kinds by the name of their metrics (``reconfiguration_time_<name>``).
EVENT_NAMES = {SWITCH: "switch", FAIL: "failure", ARRIVE: "arrival"}


def _rms(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """RMS over the masked times and all followers of (B, T, N) values -> (B,)."""
    if not mask.any():
        return np.full(values.shape[0], np.nan)
    return np.sqrt(np.mean(values[:, mask] ** 2, axis=(1, 2)))


def _live_rms(values: np.ndarray, live: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """RMS over the masked times and the live followers of (B, T, N) values -> (B,)."""
    if not mask.any():
        return np.full(values.shape[0], np.nan)
    alive = live[:, mask]
    squares = np.where(alive, values[:, mask] ** 2, 0.0).sum(axis=(1, 2))
    count = alive.sum(axis=(1, 2))
    return np.where(count > 0, np.sqrt(squares / np.maximum(count, 1)), np.nan)


def _fixed_fleet(record: EpisodeRecord) -> bool:
    """Whether all N followers drive through the whole record and no fleet event happens:
    SPEC §7.3's metrics about the true leader then apply as written."""
    if not record.fleet_managed:
        return True
    return bool(record.live().all()) and not (record.event_step >= 0).any()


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


def lyapunov_traces(record: EpisodeRecord) -> tuple[np.ndarray, np.ndarray]:
    """``V~(t) = U + sum 1/2 nu^T M_bar nu`` (SPEC §4.1) and ``W(t) = U + sum 1/2 e~^T M_bar e~``
    with ``e~ = nu - J^-1 x_c_dot`` (SPEC §4.3), each (B, T+1) [J]: the robots' true
    ``M_bar``, U about the leader estimate (what the followers control) with the
    *controller's* gains (``record.potential_gains``)."""
    return record.lyapunov(), record.tracking_lyapunov()


def _live_accuracy(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Items 1-4 of a changing fleet: the recorded radius, spacing and shape errors over the
    live followers per window, the settling time of the fleet formation error; no phase
    drift (the polygon's size and order change)."""
    live = record.live()
    out: dict[str, np.ndarray] = {}
    for name in ERROR_WINDOWS:
        mask = record.window(name)
        for key in ("radius", "spacing", "shape"):
            out[f"{key}_rms_{name}"] = _live_rms(record.metrics[f"{key}_error"], live, mask)
    out["settling_time"] = settling_time(record.time, record.fleet_rms("formation_error"),
                                         record.window("hold"), record.side)
    out["phase_drift"] = np.full(record.num_envs, np.nan)
    return out


def _accuracy(record: EpisodeRecord, p: np.ndarray) -> dict[str, np.ndarray]:
    """Items 1-4 (radius, spacing, shape RMS per window; settling time) and the phase drift."""
    if not _fixed_fleet(record):
        return _live_accuracy(record)
    leader = record.leader_positions          # each env's own true leader (B, T+1, 2)
    radius_error, spacing_error, shape_error, phase = formation_errors(
        p, leader, record.radius, record.side)
    out: dict[str, np.ndarray] = {}
    for name in ERROR_WINDOWS:
        mask = record.window(name)
        out[f"radius_rms_{name}"] = _rms(radius_error, mask)
        out[f"spacing_rms_{name}"] = _rms(spacing_error, mask)
        out[f"shape_rms_{name}"] = _rms(shape_error, mask)
    combined = np.sqrt(np.mean(radius_error**2, axis=-1) + np.mean(spacing_error**2, axis=-1))
    out["settling_time"] = settling_time(record.time, combined, record.window("hold"),
                                         record.side)
    moving = record.window("moving")
    if moving.sum() >= 2:
        unwrapped = np.unwrap(phase[:, moving], axis=1)
        out["phase_drift"] = 60.0 * np.polyfit(record.time[moving], unwrapped.T, 1)[0]
    else:
        out["phase_drift"] = np.full(record.num_envs, np.nan)
    return out


def _safety_and_effort(record: EpisodeRecord, p: np.ndarray) -> dict[str, np.ndarray]:
    """Items 5-6: minimum distances, unsafe fraction; J_tau, peak, variation, saturation."""
    out: dict[str, np.ndarray] = {}
    live = record.live()                 # absent and failed rows are no follower's distances
    pair = np.where(live, record.metrics["min_pair_distance"], np.inf)
    to_leader = np.where(live, np.linalg.norm(p - record.leader_positions[:, :, None, :],
                                              axis=-1), np.inf)
    out["min_distance_ff"] = pair.min(axis=(1, 2))
    out["min_distance_fl"] = to_leader.min(axis=(1, 2))
    unsafe = ((pair < record.collision_distance)
              | (to_leader < record.collision_distance)).any(axis=-1)
    out["unsafe_fraction"] = unsafe.mean(axis=1)
    squared = record.effort()                                           # (B, T, N)
    out["effort"] = squared.sum(axis=(1, 2)) * record.control_dt
    out["peak_torque"] = np.sqrt(squared.max(axis=(1, 2)))
    out.update(_torque_use(record, live[:, :-1]))
    return out


def _torque_use(record: EpisodeRecord, driving: np.ndarray) -> dict[str, np.ndarray]:
    """Torque variation [N m/s] and saturated fraction over the followers ``driving``
    (B, T, N) during each step (the torques of the others are ignored by the simulator)."""
    tau = record.applied_torques()
    both = (driving[:, 1:] & driving[:, :-1])[..., None]
    variation = np.where(both, np.abs(np.diff(tau, axis=1)), 0.0).sum(axis=(1, 2, 3))
    saturated = np.abs(tau) >= record.torque_limit * (1 - 1e-12)
    if record.status is None:
        fraction = saturated.mean(axis=(1, 2, 3))
    else:
        fraction = (np.where(driving[..., None], saturated, False).sum(axis=(1, 2, 3))
                    / np.maximum(2 * driving.sum(axis=(1, 2)), 1))
    return {"torque_variation": variation / record.time[-1], "saturation": fraction}


def _lyapunov(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Item 7: the largest one-step rises of V~ in the hold and of W before T_end [J]
    (NaN for a changing fleet: U is defined over a fixed set of followers)."""
    if not _fixed_fleet(record):
        nan = np.full(record.num_envs, np.nan)
        return {"lyapunov_rise_hold": nan, "lyapunov_rise_hold_after_start": nan,
                "w_rise": nan.copy()}
    v_tilde, w = lyapunov_traces(record)
    hold = record.window("hold")
    # the first control interval from rest carries the zero-order-hold error (it shrinks
    # ~600x from 20 Hz to 100 Hz); after it, V~ of C1 must not rise at all
    after_start = hold & (np.arange(len(record.time)) >= 1)
    # W is a Lyapunov function only while x_c_dot is continuous (SPEC §4.3 needs bounded
    # x_c_ddot); the leader stops abruptly at T_end, where e~ jumps by J^-1 x_c_dot.
    return {"lyapunov_rise_hold": _max_rise(v_tilde, hold),
            "lyapunov_rise_hold_after_start": _max_rise(v_tilde, after_start),
            "w_rise": _max_rise(w, record.time < record.moving_end)}


def _neural(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Item 8, for policies reporting NN diagnostics (after each policy step k = 0..T-1)."""
    diagnostics = record.diagnostics
    if "tracking_error" not in diagnostics:
        return {}
    step_moving = record.window("moving")[:-1]      # the step-k windows
    return {"nn_tracking_rms_moving": _rms(diagnostics["tracking_error"], step_moving),
            "filtered_error_rms": np.sqrt(np.mean(diagnostics["filtered_error"] ** 2,
                                                  axis=(1, 2))),
            "max_output_weight_norm": diagnostics["output_weight_norm"].max(axis=(1, 2)),
            "max_hidden_weight_norm": diagnostics["hidden_weight_norm"].max(axis=(1, 2))}


def episode_metrics(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """SPEC §7.3 items 1-8 for each episode of ``record``, name -> (B,).

    Errors [m] are about the true leader x_c; effort ``J_tau = sum_i int ||tau_i||^2 dt``
    [N^2 m^2 s]; ``lyapunov_rise_hold`` is max(delta V~) over the hold
    (``..._after_start``: without the first control step), ``w_rise`` max(delta W)
    before the leader's stop at T_end [J]; ``phase_drift`` the rotation rate of the fitted
    polygon in the moving window [rad/min]; NN entries only for policies reporting them.
    """
    p = record.follower_states[..., :2]
    return {**_accuracy(record, p), **_safety_and_effort(record, p), **_lyapunov(record),
            **_neural(record)}


def episode_values(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Per-episode values (B,): SPEC §7.3's metrics, the return (the sum of all followers'
    rewards, the centralized id's return) and ``collision_steps`` (the number of follower
    steps in collision, SPEC §7.3 item 5)."""
    values = episode_metrics(record)
    values["return"] = record.rewards.sum(axis=(1, 2))
    values["collision_steps"] = ((record.step_infos["collisions"] > 0).sum(axis=(1, 2))
                                 .astype(float))
    if record.fleet_managed:
        values.update(fleet_metrics(record))
    return values


# ---------------------------------------------------------------------- fleet management
def reconfiguration(time: np.ndarray, error: np.ndarray, event_step: np.ndarray,
                    collisions: np.ndarray, threshold: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Reconfiguration time [s] and collisions during it of every event, each (B, E).

    Event e at record index ``s = event_step[b, e]`` (-1: padding) opens a window that ends
    before the next event of a later step, or at the record's end. Its reconfiguration time
    is ``time[q] - time[s]`` for the first index q of the window from which the fleet error
    ``error`` (B, T+1) stays <= ``threshold`` to the window's end (0 if it never exceeds
    it), ``inf`` if it exceeds it at the window's last index. Its collisions are the sum of
    ``collisions`` (B, T+1), follower-steps in collision reached at each index, over the
    indices ``s < k <= q`` (to the window's end when unsettled). NaN for padding and for
    events after the record's end.
    """
    steps = np.asarray(event_step, dtype=np.int64)
    count = error.shape[1]
    valid = (steps >= 0) & (steps < count)
    start = np.where(valid, steps, count)
    later = start[:, None, :] > start[:, :, None]                       # (B, E, E')
    end = np.where(later, start[:, None, :], count).min(axis=-1, initial=count)
    index = np.arange(count)
    inside = (index >= start[..., None]) & (index < end[..., None])     # (B, E, T+1)
    above = inside & (error > threshold)[:, None, :]
    exceeded = above.any(axis=-1)
    last = count - 1 - np.argmax(above[..., ::-1], axis=-1)
    unsettled = exceeded & (last == end - 1)
    settle = np.where(exceeded, last + 1, start)
    clip = np.minimum(np.stack([settle, start]), count - 1)
    duration = np.where(unsettled, np.inf, time[clip[0]] - time[clip[1]])
    through = np.where(unsettled, end - 1, settle)
    during = (index > start[..., None]) & (index <= through[..., None])
    hits = np.where(during, collisions[:, None, :], 0).sum(axis=-1).astype(float)
    return np.where(valid, duration, np.nan), np.where(valid, hits, np.nan)


def _over_events(values: np.ndarray, chosen: np.ndarray, mean: bool) -> np.ndarray:
    """The mean (or sum) of (B, E) values over the ``chosen`` events -> (B,); NaN for an
    episode without one (an unsettled event's inf stays inf)."""
    total = np.where(chosen, values, 0.0).sum(axis=-1)
    count = chosen.sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1) if mean else total, np.nan)


def reconfiguration_metrics(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Per episode (B,): ``reconfiguration_time`` (mean over its events) [s] and
    ``reconfiguration_collisions`` (their sum), and both per event kind
    (``..._switch``, ``..._failure``, ``..._arrival``) for the kinds that occur in the
    record. The fleet error is :meth:`EpisodeRecord.fleet_rms` of ``formation_error``, the
    threshold ``SETTLING_FRACTION * side`` (0.05 L). Empty without events."""
    events = record.event_step >= 0
    if not events.any():
        return {}
    hits = (record.step_infos["collisions"] > 0).sum(axis=-1)
    hits = np.concatenate([np.zeros_like(hits[:, :1]), hits], axis=1)   # none at reset
    time, collisions = reconfiguration(record.time, record.fleet_rms("formation_error"),
                                       record.event_step, hits,
                                       SETTLING_FRACTION * record.side)
    events &= np.isfinite(collisions)      # events after a shortened record's end
    out = {"reconfiguration_time": _over_events(time, events, mean=True),
           "reconfiguration_collisions": _over_events(collisions, events, mean=False)}
    for kind, name in EVENT_NAMES.items():
        chosen = events & (record.event_kind == kind)
        if chosen.any():
            out[f"reconfiguration_time_{name}"] = _over_events(time, chosen, mean=True)
            out[f"reconfiguration_collisions_{name}"] = _over_events(collisions, chosen,
                                                                     mean=False)
    return out


def fleet_metrics(record: EpisodeRecord) -> dict[str, np.ndarray]:
    """Fleet management's metrics of a fleet-managed record, name -> (B,): the RMS of
    ``formation_error`` over the live followers per window [m] (``formation_rms_<window>``),
    the mean ``broadcast_age`` of the live followers [s] and
    :func:`reconfiguration_metrics`."""
    if not record.fleet_managed:
        raise ValueError("fleet_metrics needs a fleet-managed record (record.status is None)")
    live = record.live()
    out = {f"formation_rms_{name}": _live_rms(record.metrics["formation_error"], live,
                                              record.window(name))
           for name in ERROR_WINDOWS}
    age = np.where(live, record.metrics["broadcast_age"], 0.0).sum(axis=(1, 2))
    out["broadcast_age_mean"] = age / np.maximum(live.sum(axis=(1, 2)), 1)
    out.update(reconfiguration_metrics(record))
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
