"""Figures of an episode or an evaluation from :class:`fleet_env.recording.EpisodeRecord`s.

A record holds B episodes; the single-episode figures draw episode ``env`` (default 0), the
comparison figure all of them.

matplotlib is imported on first use and only through its object-oriented API
(``matplotlib.figure.Figure``, no pyplot state), so plotting works headless (Agg) and in
parallel. Every ``plot_*`` function returns the Figure; :func:`save_figure` writes a PNG.
The ``draw_*`` functions draw into given axes, for composing figures.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from fleet_env.fleet import ABSENT, ARRIVE, FAIL, SWITCH
from fleet_env.formation import formation_errors, polygon_offsets
from fleet_env.recording import EpisodeRecord

FOLLOWER_COLORS = ("tab:blue", "tab:orange", "tab:cyan", "tab:olive", "tab:pink", "tab:brown")
ERROR_KEYS = (("radius_error", "radius error $e_c$ [m]"),
              ("spacing_error", "spacing error $e_s$ [m]"),
              ("shape_error", "shape error [m]"))
NEES_DOF = 3            # pose [x, y, phi]
NEES_CONFIDENCE = 0.95
#: One colour per controller label in every figure (demo, evaluation, reproduction): the
#: thesis's reference controllers by their labels; other labels (learned policies) take the
#: colours of :data:`OTHER_COLORS` in the order they come.
LABEL_COLORS = {"C1": "tab:red", "C1-FF": "tab:orange", "C2": "tab:blue", "C2-PD": "tab:cyan"}
OTHER_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:gray")
#: SPEC §7.3's moving window (t_hold < t < T_end), shaded in the time plots; translucent, so
#: it never hides a trace drawn on a twin axis below it.
WINDOW_STYLE = {"color": "0.55", "alpha": 0.15, "lw": 0, "zorder": 0}
WINDOW_LABEL = "leader moving (SPEC §7.3 window)"
#: Fleet events (docs/fleet_management.md): colour, path marker and legend name per kind.
EVENT_STYLES = {SWITCH: ("tab:green", "D", "switch"), FAIL: ("tab:red", "X", "failure"),
                ARRIVE: ("tab:purple", "P", "arrival")}


def label_colors(labels) -> dict[str, str]:
    """The colour of each label: :data:`LABEL_COLORS` for the reference controllers, the
    next unused of :data:`OTHER_COLORS` for the others."""
    others = iter(c for c in OTHER_COLORS * (1 + len(labels) // len(OTHER_COLORS)))
    return {label: LABEL_COLORS[label] if label in LABEL_COLORS else next(others)
            for label in labels}


def _figure(rows: int = 1, cols: int = 1, size: tuple[float, float] = (6.4, 4.8), **kwargs):
    from matplotlib.figure import Figure  # lazy: matplotlib only when plotting
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kwargs)
    return fig, axes


def _color(i: int) -> str:
    return FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]


def _check(record: EpisodeRecord) -> EpisodeRecord:
    if not isinstance(record, EpisodeRecord):
        raise TypeError(f"expected an EpisodeRecord, got {type(record).__name__}")
    return record


def _mark_windows(ax, record: EpisodeRecord, label: bool = True) -> None:
    """Shade SPEC §7.3's moving window (t_hold < t < T_end) when it lies in the record
    (``label``: with a legend entry that says what the shading is)."""
    t0, t1 = record.time[0], record.time[-1]
    start, end = max(record.hold_time, t0), min(record.moving_end, t1)
    if end > start:
        ax.axvspan(start, end, **WINDOW_STYLE, label=WINDOW_LABEL if label else "_window")


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` (PNG unless ``path`` says otherwise), creating the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


# ---------------------------------------------------------------------- single episode
def draw_trajectories(ax, record: EpisodeRecord, env: int = 0) -> None:
    """Leader (true, estimated), follower paths, start/end points, final desired polygon."""
    estimate, states = record.estimate_position[env], record.follower_states[env]
    ax.plot(*record.leader_position.T, color="black", lw=1.5, label="leader (true)")
    ax.plot(*record.leader_position[0], ">", color="black", ms=6, label="_leader start")
    ax.plot(*estimate.T, color="tab:red", lw=1.0, ls="--", label="leader (estimate)")
    for i, agent in enumerate(record.agents):
        path = states[:, i, :2]
        ax.plot(*path.T, color=_color(i), lw=1.0, label=agent)
        ax.plot(*path[0], "o", color=_color(i), ms=4, mfc="white", label="_start")
        ax.plot(*path[-1], "o", color=_color(i), ms=5, label="_end")
    center, points = estimate[-1], states[-1, :, :2]
    phase = formation_errors(points, center, record.radius, record.side)[3]
    polygon = center + polygon_offsets(record.n_followers, record.side, float(phase))
    ax.fill(*polygon.T, fill=False, ec="tab:green", lw=1.5, label="desired polygon (final)")
    mapped, true = record.landmarks(env)
    if len(true):
        ax.plot(*true.T, "x", color="0.6", ms=4, label="landmarks (true)")
    if len(mapped):
        ax.plot(*mapped.T, ".", color="tab:purple", ms=5, label="landmarks (mapped)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize="small", loc="best")
    ax.set_title("trajectories")


def plot_trajectories(record: EpisodeRecord, env: int = 0) -> object:
    fig, axes = _figure(size=(7.0, 5.0))
    draw_trajectories(axes[0, 0], _check(record), env)
    return fig


def draw_error(ax, record: EpisodeRecord, key: str, label: str, env: int = 0) -> None:
    """One per-follower formation error over time, and its RMS over the fleet (thick)."""
    _mark_windows(ax, record)
    for i, agent in enumerate(record.agents):
        ax.plot(record.time, record.metrics[key][env, :, i], color=_color(i), lw=0.8,
                label=agent)
    ax.plot(record.time, record.fleet_rms(key)[env], color="black", lw=1.6, label="RMS")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel(label)


def plot_formation_errors(record: EpisodeRecord, env: int = 0) -> object:
    """Radius, neighbour-spacing and shape errors over time (SPEC §7.3, items 1-3)."""
    fig, axes = _figure(3, 1, size=(7.0, 6.5), sharex=True)
    for ax, (key, label) in zip(axes[:, 0], ERROR_KEYS):
        draw_error(ax, _check(record), key, label, env)
    axes[0, 0].legend(fontsize="small", ncol=record.n_followers + 1, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title("formation errors (shaded: leader moving)")
    return fig


def draw_effort(ax, record: EpisodeRecord, env: int = 0) -> None:
    """Largest wheel torque of each follower per step, with the torque limit."""
    _mark_windows(ax, record)
    t = record.time[1:]
    for i, agent in enumerate(record.agents):
        ax.plot(t, np.abs(record.torques[env, :, i]).max(axis=-1), color=_color(i), lw=0.8,
                label=agent)
    ax.axhline(record.torque_limit, color="tab:red", ls=":", lw=1.0, label="limit")
    ax.set_ylabel(r"max$_k |\tau_k|$ [N m]")


def draw_cumulative_cost(ax, record: EpisodeRecord, env: int = 0) -> None:
    """J_tau(t) = sum_i int_0^t ||tau_i||^2 dt (SPEC §7.3, item 6)."""
    _mark_windows(ax, record)
    squared = record.effort()[env].sum(axis=-1)
    cost = np.concatenate(([0.0], np.cumsum(squared) * record.control_dt))
    ax.plot(record.time, cost, color="black", lw=1.2, label=r"$J_\tau$")
    ax.set_ylabel(r"$J_\tau$ [N$^2$ m$^2$ s]")


def plot_control_effort(record: EpisodeRecord, env: int = 0) -> object:
    fig, axes = _figure(2, 1, size=(7.0, 5.0), sharex=True)
    draw_effort(axes[0, 0], _check(record), env)
    draw_cumulative_cost(axes[1, 0], record, env)
    axes[0, 0].legend(fontsize="small", ncol=record.n_followers + 1, loc="upper right")
    axes[0, 0].set_title("control effort")
    axes[1, 0].set_xlabel("t [s]")
    return fig


def draw_lyapunov(ax, record: EpisodeRecord, env: int = 0) -> None:
    """V~ = U + sum_i 1/2 nu_i^T M_bar nu_i and its two parts (SPEC §4.1 / §7.3 item 7), U
    with the controller's gains (``record.potential_gains``)."""
    _mark_windows(ax, record)
    potential, kinetic = record.potential()[env], record.kinetic_energy()[env]
    ax.plot(record.time, potential + kinetic, color="black", lw=1.5, label=r"$\tilde V$")
    ax.plot(record.time, potential, color="tab:green", lw=0.9, ls="--", label="U")
    ax.plot(record.time, kinetic, color="tab:purple", lw=0.9, ls=":", label="kinetic")
    if np.all(potential + kinetic > 0):
        ax.set_yscale("log")
    ax.set_ylabel("energy [J]")
    ax.legend(fontsize="small", loc="upper right")


def plot_lyapunov(record: EpisodeRecord, env: int = 0) -> object:
    fig, axes = _figure(size=(7.0, 4.0))
    draw_lyapunov(axes[0, 0], _check(record), env)
    axes[0, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(r"Lyapunov trace $\tilde V(t)$")
    return fig


def nees_band(dof: int = NEES_DOF, confidence: float = NEES_CONFIDENCE) -> tuple[float, float]:
    """Two-sided chi-square interval of one run's NEES (SPEC §5.5 with N = 1)."""
    from scipy.stats import chi2
    tail = 0.5 * (1.0 - confidence)
    return float(chi2.ppf(tail, dof)), float(chi2.ppf(1.0 - tail, dof))


def draw_slam_error(ax_error, ax_nees, record: EpisodeRecord, env: int = 0) -> None:
    """Leader estimate error ||x_c - x_c_hat|| and, when present, the pose NEES with its band;
    ``ax_nees`` may be a twin of ``ax_error`` (the window is shaded once, and one legend lists
    the lines of both). Legends sit above their axes, outside them, so they hide no data."""
    twin = ax_nees.bbox.bounds == ax_error.bbox.bounds
    _mark_windows(ax_error, record)
    ax_error.plot(record.time, record.estimate_error[env], color="tab:red", lw=1.0,
                  label="leader estimate error")
    ax_error.set_ylabel("estimate error [m]")
    nees = record.nees[env]
    finite = np.isfinite(nees)
    if finite.any():
        if not twin:
            _mark_windows(ax_nees, record)
        low, high = nees_band()
        ax_nees.plot(record.time[finite], nees[finite], color="black", lw=0.8,
                     label="pose NEES (right)" if twin else "NEES")
        ax_nees.axhspan(low, high, color="tab:green", alpha=0.15,
                        label=f"NEES {NEES_CONFIDENCE:.0%} $\\chi^2_{NEES_DOF}$ band")
        ax_nees.set_yscale("log")
        if not twin:
            _legend_above(ax_nees, ax_nees.get_legend_handles_labels()[0])
    if twin or not finite.any():
        handles = [h for ax in (ax_error, ax_nees) for h in ax.get_legend_handles_labels()[0]]
        _legend_above(ax_error, handles)
    if not finite.any():
        ax_nees.text(0.5, 0.85, "no NEES: truth localization", ha="center", va="center",
                     transform=ax_nees.transAxes, color="0.4")
    ax_nees.set_ylabel("pose NEES")


def _legend_above(ax, handles) -> None:
    """A legend of ``handles`` in two columns just above ``ax``, outside the data area (the
    constrained layout makes room for it)."""
    ax.legend(handles=handles, fontsize="small", ncol=2, loc="lower left",
              bbox_to_anchor=(0.0, 1.01), borderaxespad=0.0, frameon=False)


def plot_slam_error(record: EpisodeRecord, env: int = 0) -> object:
    fig, axes = _figure(2, 1, size=(7.0, 5.6), sharex=True)
    draw_slam_error(axes[0, 0], axes[1, 0], _check(record), env)
    fig.suptitle("leader localization")   # above the legend of the top axes
    axes[1, 0].set_xlabel("t [s]")
    return fig


def plot_episode(record: EpisodeRecord, env: int = 0) -> object:
    """One-page summary: trajectories, errors, effort, Lyapunov trace and SLAM error."""
    fig, axes = _figure(3, 2, size=(12.0, 11.0))
    record = _check(record)
    draw_trajectories(axes[0, 0], record, env)
    draw_error(axes[0, 1], record, "shape_error", "shape error [m]", env)
    draw_error(axes[1, 0], record, "radius_error", "radius error $e_c$ [m]", env)
    draw_effort(axes[1, 1], record, env)
    draw_lyapunov(axes[2, 0], record, env)
    nees_axis = axes[2, 1].twinx()
    draw_slam_error(axes[2, 1], nees_axis, record, env)
    # the twin (NEES band) is drawn above by default and would hide the error line
    axes[2, 1].set_zorder(nees_axis.get_zorder() + 1)
    axes[2, 1].patch.set_visible(False)
    for ax in (axes[0, 1], axes[1, 0], axes[1, 1], axes[2, 0], axes[2, 1]):
        ax.set_xlabel("t [s]")
    title = f"{record.scenario}, n = {record.n_followers}"
    fig.suptitle(f"{title} ({record.label})" if record.label else title)
    return fig


# ---------------------------------------------------------------------- evaluation
def plot_comparison(records: Mapping[str, EpisodeRecord], metric: str = "shape_error"
                    ) -> object:
    """Evaluation figure: for each label (e.g. controller), the fleet RMS of ``metric`` over
    time (mean over the record's B episodes, min-max band) and the control cost J_tau
    (mean, min-max)."""
    if not isinstance(records, Mapping) or not records:
        raise ValueError("records must be a non-empty mapping {label: EpisodeRecord}")
    fig, axes = _figure(1, 2, size=(11.0, 4.2), width_ratios=(3, 1))
    ax, ax_cost = axes[0]
    colors = label_colors(list(records))
    for i, (label, record) in enumerate(records.items()):
        curves, t = _check(record).fleet_rms(metric), record.time
        episodes = f"{record.num_envs} episode{'s' if record.num_envs > 1 else ''}"
        ax.plot(t, curves.mean(axis=0), color=colors[label], lw=1.4,
                label=f"{label} (mean of {episodes})" if record.num_envs > 1 else label)
        if record.num_envs > 1:
            ax.fill_between(t, curves.min(axis=0), curves.max(axis=0), color=colors[label],
                            alpha=0.2)
        costs = record.control_cost()
        ax_cost.bar(i, costs.mean(), color=colors[label],
                    yerr=[[costs.mean() - costs.min()], [costs.max() - costs.mean()]])
    _mark_windows(ax, next(iter(records.values())))
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{metric.replace('_', ' ')} RMS [m]")
    title = "shaded: min-max over the episodes" if any(
        r.num_envs > 1 for r in records.values()) else None
    ax.legend(fontsize="small", title=title, title_fontsize="small")
    ax_cost.set_xticks(range(len(records)), list(records), rotation=30, ha="right")
    ax_cost.set_ylabel(r"$J_\tau$ [N$^2$ m$^2$ s]")
    ax_cost.set_title("control cost")
    return fig


# ---------------------------------------------------------------------- fleet management
def draw_event_lines(ax, record: EpisodeRecord, env: int = 0) -> None:
    """A dotted vertical line at each fleet event of episode ``env``, coloured by kind."""
    named = set()
    for step, kind, _ in _check(record).events(env):
        color, _, name = EVENT_STYLES[int(kind)]
        ax.axvline(record.time[step], color=color, ls=":", lw=1.3,
                   label=f"_{name}" if kind in named else name)
        named.add(kind)


def draw_fleet_paths(ax, record: EpisodeRecord, env: int = 0) -> None:
    """Leader and follower paths while present (an absent follower's steps are left out),
    each failure and arrival marked where the follower was, each switch at the leader."""
    states = _check(record).follower_states[env, :, :, :2]
    present = (np.ones(states.shape[:2], dtype=bool) if record.status is None
               else record.status[env] != ABSENT)
    ax.plot(*record.leader_position.T, color="black", lw=1.5, label="leader (true)")
    for i, agent in enumerate(record.agents):
        path = np.where(present[:, i, None], states[:, i], np.nan)
        ax.plot(*path.T, color=_color(i), lw=1.0, label=agent)
        shown = np.flatnonzero(present[:, i])
        if len(shown):
            ax.plot(*path[shown[-1]], "o", color=_color(i), ms=5, label="_end")
    named = set()
    for step, kind, follower in record.events(env):
        color, marker, name = EVENT_STYLES[int(kind)]
        point = record.leader_position[step] if follower < 0 else states[step, follower]
        ax.plot(*point, marker, color=color, ms=10, mec="black",
                label=f"_{name}" if kind in named else name)
        named.add(kind)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize="small", loc="best")


def plot_fleet_events(records: Mapping[str, EpisodeRecord], env: int = 0,
                      threshold: float | None = None) -> object:
    """A fleet task through its events: the paths of episode ``env`` of the first record
    (events marked) and, for every label, the formation error over the live followers over
    time with the event lines and the settling ``threshold`` [m] (default 0.05 L)."""
    if not isinstance(records, Mapping) or not records:
        raise ValueError("records must be a non-empty mapping {label: EpisodeRecord}")
    fig, axes = _figure(1, 2, size=(13.0, 5.0), width_ratios=(1, 1.3))
    first_label, first = next(iter(records.items()))
    draw_fleet_paths(axes[0, 0], first, env)
    axes[0, 0].set_title(f"paths, {first_label}, episode {env}")
    ax = axes[0, 1]
    _mark_windows(ax, first)
    colors = label_colors(list(records))
    for label, record in records.items():
        ax.plot(record.time, _check(record).fleet_rms("formation_error")[env],
                color=colors[label], lw=1.2, label=label)
    draw_event_lines(ax, first, env)
    ax.axhline(0.05 * first.side if threshold is None else threshold, color="0.3", ls="--",
               lw=0.8, label="0.05 L")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("formation error, live followers, RMS [m]")
    ax.legend(fontsize="small", loc="upper right")
    ax.set_title("formation error through the events")
    return fig
