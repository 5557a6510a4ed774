"""Reproduce the thesis's formation results (Ch. 4.7-4.8, Figs. 4.5-4.10) with numbers.

Runs S1 and S2 with n = 3, 4, 5 followers, known and unknown dynamics (SPEC §1.4), and every
reference controller (C1 ``pf_fbl``, C1-FF ``pf_fbl_ff``, C2 ``nn_adaptive``, C2-PD
``nn_pd``), 20 seeds per cell in one batched rollout; plus two studies on S2, n = 3, unknown
plant: the reference-model variant of C2 (hybrid/closed/open, SPEC §6.4) and the inner/outer
bandwidth rule. Writes to ``--out``:

* ``metrics.md`` / ``metrics.csv``: SPEC §7.3 metrics, mean and 95 % interval per cell;
* ``variants.md``, ``bandwidth.md`` (+ CSV): the two studies;
* ``fig4_5_star_s1.png`` ... ``fig4_10_map_nn.png``, ``fig_errors_*.png``: the figures.

Usage::

    fleet-env reproduce --quick --out /tmp/quick      # S2, n = 3, 2 seeds (out/reproduce)
    python benchmarks/reproduce_thesis.py              # full run into benchmarks/results
                                                       # (about 10 min on 2 cores)

or, from Python, ``run_reproduction(out_dir, quick=True)``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluation.metrics import Interval, episode_metrics, format_interval, summarize
from baselines.evaluation.rollout import rollout
from baselines.jobs import (
    Job,
    add_config_overrides,
    int_at_least,
    print_written,
    progress_bar,
    usage_errors,
)
from baselines.policies.neural_adaptive import NeuralAdaptivePolicy
from baselines.policies.protocol import EnvSpec
from baselines.policies.registry import LABELS, make_policy
from fleet_env.config import make_config
from fleet_env.control import NeuralGains, ReferenceGains
from fleet_env.formation import angular_order
from fleet_env.recording import EpisodeRecord
from fleet_env.scenarios import S1_WAYPOINTS, S2_WAYPOINTS

PATHS = {"thesis_s1": "S1", "thesis_s2": "S2"}
DEFAULT_OUT = Path("out") / "reproduce"   # relative to the working directory
RECORDS_PER_CELL = 5   # episodes kept for the figures (the first seeds)


@dataclass(frozen=True)
class Cell:
    """One table row: a configuration, a controller and optional gain overrides."""

    scenario: str
    n: int
    dynamics: str
    controller: str
    overrides: tuple[tuple[str, Any], ...] = ()
    study: str = "main"
    localization: str = "truth"   # SPEC §7.4's setting; the "slam" study uses "ekf_slam"

    @property
    def label(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in self.overrides)
        name = LABELS[self.controller]
        return f"{name} ({extra})" if extra else name

    @property
    def key(self) -> tuple:
        return (self.scenario, self.n, self.dynamics, self.controller, self.overrides,
                self.localization)


# (key, header, scale, decimals or format spec): the columns of the markdown tables
ACCURACY = [("radius_rms_hold", "e_c hold [mm]", 1e3, 1),
            ("radius_rms_moving", "e_c mov [mm]", 1e3, 2),
            ("radius_rms_tail", "e_c tail [mm]", 1e3, 2),
            ("spacing_rms_moving", "e_s mov [mm]", 1e3, 2),
            ("shape_rms_hold", "E_shape hold [mm]", 1e3, 1),
            ("shape_rms_moving", "E_shape mov [mm]", 1e3, 2),
            ("shape_rms_tail", "E_shape tail [mm]", 1e3, 2),
            ("settling_time", "t_s [s]", 1.0, 1)]
EFFORT = [("min_distance_ff", "d_min FF [m]", 1.0, 2), ("min_distance_fl", "d_min FL [m]", 1.0, 2),
          ("effort", "J_τ", 1.0, 2), ("peak_torque", "peak ‖τ‖ [N m]", 1.0, 2),
          ("torque_variation", "TV(τ) [N m/s]", 1.0, 2), ("saturation", "sat. [%]", 100.0, 1),
          ("lyapunov_rise_hold", "max ΔṼ hold [J]", 1.0, ".1e"),
          ("lyapunov_rise_hold_after_start", "max ΔṼ hold, k ≥ 1 [J]", 1.0, ".1e"),
          ("w_rise", "max ΔW, t < T_end [J]", 1.0, ".1e"),
          ("nn_tracking_rms_moving", "NN trk [mm]", 1e3, 2),
          ("max_output_weight_norm", "max ‖W‖_F", 1.0, 2),
          ("max_hidden_weight_norm", "max ‖V‖_F", 1.0, 2)]
STUDY = [("radius_rms_moving", "e_c mov [mm]", 1e3, 2),
         ("spacing_rms_moving", "e_s mov [mm]", 1e3, 2),
         ("shape_rms_moving", "E_shape mov [mm]", 1e3, 2), ("settling_time", "t_s [s]", 1.0, 1),
         ("effort", "J_τ", 1.0, 1), ("peak_torque", "peak ‖τ‖ [N m]", 1.0, 2),
         ("nn_tracking_rms_moving", "NN trk [mm]", 1e3, 2),
         ("max_output_weight_norm", "max ‖W‖_F", 1.0, 2)]


def main_cells(quick: bool) -> list[Cell]:
    scenarios = ["thesis_s2"] if quick else list(PATHS)
    sizes = [3] if quick else [3, 4, 5]
    return [Cell(s, n, dyn, c) for s in scenarios for n in sizes for dyn in ("known", "unknown")
            for c in LABELS]


def study_cells() -> list[Cell]:
    variants = [Cell("thesis_s2", 3, "unknown", c, (("variant", v),), "variants")
                for v in ("hybrid", "closed", "open") for c in ("nn_adaptive", "nn_pd")]
    variants.append(Cell("thesis_s2", 3, "unknown", "nn_adaptive", (("feedforward", False),),
                         "variants"))
    sweep = [(("center_gain", 10.0),), (("center_gain", 13.0),), (("center_gain", 15.0),),
             (("center_gain", 20.0),), (("center_gain", 40.0),),
             (("center_gain", 40.0), ("error_gain", (80.0, 80.0)), ("error_slope", 4.0)),
             (("error_gain", (10.0, 5.0)), ("error_slope", 1.0))]
    bandwidth = [Cell("thesis_s2", 3, "unknown", "nn_adaptive", (("variant", v),) + case,
                      "bandwidth") for v in ("closed", "hybrid") for case in sweep]
    slam = [Cell("thesis_s2", 3, dyn, c, study="slam", localization="ekf_slam")
            for dyn in ("known", "unknown") for c in LABELS]
    return variants + bandwidth + slam


STUDIES = ("main", "variants", "bandwidth", "slam")
CELL_FIELDS = {"n_followers", "scenario", "dynamics", "localization"}   # set by each cell
SLAM_COLUMNS = STUDY[:4] + [("effort", "J_τ", 1.0, 1),
                            ("torque_variation", "TV(τ) [N m/s]", 1.0, 2),
                            ("peak_torque", "peak ‖τ‖ [N m]", 1.0, 2)]


@dataclass
class CellResult:
    cell: Cell
    metrics: dict[str, Interval] = field(default_factory=dict)
    records: list[EpisodeRecord] = field(default_factory=list)
    bandwidth_ratio: float = float("nan")
    wall_time: float = 0.0
    failure: str = ""


def _policy(cell: Cell, config):
    overrides = dict(cell.overrides)
    if cell.study != "bandwidth":
        return make_policy(cell.controller, config, **overrides)
    # the bandwidth study runs below the rule on purpose: build the policy without the check
    ref_fields = {"center_gain", "agent_gain", "damping", "mass", "feedforward", "variant"}
    reference = ReferenceGains(**{k: v for k, v in overrides.items() if k in ref_fields})
    neural = NeuralGains(**{k: v for k, v in overrides.items() if k not in ref_fields})
    return NeuralAdaptivePolicy(EnvSpec.from_env(config), reference, neural,
                                enforce_bandwidth=False)


def run_cell(cell: Cell, seeds: Sequence[int], config_overrides: dict[str, Any]) -> CellResult:
    """One batched rollout of all seeds of a cell, reduced to SPEC §7.3 intervals."""
    config = make_config(n_followers=cell.n, scenario=cell.scenario, dynamics=cell.dynamics,
                         localization=cell.localization, **config_overrides)
    policy = _policy(cell, config)
    result = CellResult(cell, bandwidth_ratio=getattr(policy, "bandwidth_ratio", float("nan")))
    try:
        run = rollout(config, policy, seeds)
    except FloatingPointError as error:   # a controller that diverges is a result, too
        result.failure = f"diverged ({error})"
        return result
    result.metrics = {k: summarize(v) for k, v in episode_metrics(run).items()}
    result.records = [run.episode(i, cell.label) for i in range(min(RECORDS_PER_CELL, len(seeds)))]
    result.wall_time = run.wall_time
    return result


# ---------------------------------------------------------------------- tables
_format = format_interval   # shared with baselines.evaluation.harness


def format_settling(interval: Interval | None) -> str:
    """A settling-time cell: the interval, or how many runs settled within the hold."""
    if interval is None:
        return "–"
    if interval.count == 0:
        return f">hold (0/{interval.total} settled)"
    return _format(interval, 1.0, 1)


def markdown_table(results: Iterable[CellResult], columns: list[tuple[str, str, float, int]],
                   extra: bool = False) -> str:
    header = ["path", "n", "plant", "controller"] + (["λ_in/ω_o"] if extra else [])
    header += [c[1] for c in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in results:
        c = r.cell
        row = [PATHS[c.scenario], str(c.n), c.dynamics, c.label]
        if extra:
            row.append(f"{r.bandwidth_ratio:.2f}")
        for key, _, scale, decimals in columns:
            if r.failure:
                row.append("diverged" if key == columns[0][0] else "")
            elif key == "settling_time":
                row.append(format_settling(r.metrics.get(key)))
            else:
                row.append(_format(r.metrics.get(key), scale, decimals))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def write_csv(results: Sequence[CellResult], path: Path) -> None:
    keys = sorted({k for r in results for k in r.metrics})
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["study", "path", "n", "plant", "controller", "overrides",
                         "bandwidth_ratio", "failure"]
                        + [f"{k}_{s}" for k in keys for s in ("mean", "ci95", "count")])
        for r in results:
            c = r.cell
            row = [c.study, PATHS[c.scenario], c.n, c.dynamics, LABELS[c.controller],
                   ";".join(f"{k}={v}" for k, v in c.overrides), f"{r.bandwidth_ratio:.4g}",
                   r.failure]
            for k in keys:
                m = r.metrics.get(k)
                row += (["", "", 0] if m is None
                        else [f"{m.mean:.6g}", f"{m.half_width:.3g}", m.count])
            writer.writerow(row)


def write_tables(results: Sequence[CellResult], out: Path, seeds: int) -> list[Path]:
    written = []
    main = [r for r in results if r.cell.study == "main"]
    note = (f"Mean ± half-width of the 95 % Student-t interval over {seeds} seeds (start "
            f"jitter, disturbance noise, NN initialisation); a count (k/{seeds}) means only k "
            f"runs had a finite value (t_s: settled within the hold). Errors are RMS over "
            f"followers and the window; the metrics are those of SPEC §7.3, computed every "
            f"control step (0.05 s).\n\n")
    if main:
        text = ("# Thesis reproduction: metrics per cell\n\n" + note
                + "## Formation accuracy\n\n" + markdown_table(main, ACCURACY)
                + "\n## Safety, effort, Lyapunov trace, NN\n\n" + markdown_table(main, EFFORT))
        written.append(out / "metrics.md")
        written[-1].write_text(text)
        write_csv(main, out / "metrics.csv")
        written.append(out / "metrics.csv")
    slam_note = ("S2, n = 3. The followers see the leader's EKF-SLAM estimate "
                 "(localization=\"ekf_slam\": nearest-neighbour association, pooled "
                 "realisations, SPEC §5.6) instead of the truth used everywhere else. As in "
                 "every table, errors are about the *true* leader x_c (SPEC §7.3), so they "
                 "include the estimate's own error (it drifts to 0.1-0.2 m over the path); "
                 "compare with the S2, n = 3 rows of metrics.md. ")
    for study, title, intro, columns, extra in (
            ("variants", "C2 reference-model variants (SPEC §6.4)",
             "S2, n = 3, unknown dynamics. ", STUDY, True),
            ("bandwidth", "Inner/outer bandwidth rule (SPEC §6.4), C2",
             "S2, n = 3, unknown dynamics. ", STUDY, True),
            ("slam", "Leader EKF-SLAM in the loop (SPEC §5.6)", slam_note, SLAM_COLUMNS,
             False)):
        rows = [r for r in results if r.cell.study == study]
        if rows:
            path = out / f"{study}.md"
            path.write_text(f"# {title}\n\n{intro}" + note
                            + markdown_table(rows, columns, extra=extra))
            write_csv(rows, out / f"{study}.csv")
            written += [path, out / f"{study}.csv"]
    return written


# ---------------------------------------------------------------------- figures
def _figure(rows: int, cols: int, size: tuple[float, float]):
    from matplotlib.figure import Figure  # lazy: matplotlib only when plotting
    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)


def _waypoint_steps(record: EpisodeRecord, waypoints: np.ndarray) -> list[int]:
    """The step at which the leader comes closest to each waypoint (after it starts moving;
    the first waypoint is the start, shown at the end of the hold)."""
    moving = np.flatnonzero(record.time >= record.hold_time)
    steps = [int(moving[0])]
    for point in waypoints[1:]:
        d = np.linalg.norm(record.leader_position[moving] - point, axis=-1)
        steps.append(int(moving[np.argmin(d)]))
    return steps


def _draw_snapshots(ax, record: EpisodeRecord, steps: Sequence[int], trails: bool = True) -> None:
    """Leader path, follower trails, and the formation polygon at the given steps."""
    from fleet_env.render.plots import FOLLOWER_COLORS
    ax.plot(*record.leader_position.T, color="black", lw=1.0, label="leader path")
    last = max(steps)
    for i in range(record.n_followers):
        color = FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]
        if trails:
            ax.plot(*record.follower_states[: last + 1, i, :2].T, color=color, lw=0.7,
                    label=record.agents[i])
    for k in steps:
        points = record.follower_states[k, :, :2]
        center = record.leader_position[k]
        order = angular_order(points, center)
        ring = points[np.r_[order, order[0]]]
        ax.plot(*ring.T, color="tab:green", lw=1.0)
        ax.plot(*points.T, "o", color="tab:green", ms=3)
        ax.plot(*center, "s", color="black", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _draw_responses(ax, record: EpisodeRecord) -> None:
    """x(t) (solid) and y(t) (dashed) of the followers and the leader (black)."""
    from fleet_env.render.plots import FOLLOWER_COLORS
    ax.plot(record.time, record.leader_position[:, 0], color="black", lw=1.2, label="leader x")
    ax.plot(record.time, record.leader_position[:, 1], color="black", lw=1.2, ls="--",
            label="leader y")
    for i in range(record.n_followers):
        color = FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]
        ax.plot(record.time, record.follower_states[:, i, 0], color=color, lw=0.8)
        ax.plot(record.time, record.follower_states[:, i, 1], color=color, lw=0.8, ls="--")
    ax.axvline(record.hold_time, color="0.6", lw=0.6)
    ax.axvline(record.moving_end, color="0.6", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("x (solid), y (dashed) [m]")


def _save(fig, path: Path, written: list[Path]) -> None:
    fig.savefig(path, dpi=80)
    written.append(path)


def write_figures(results: Sequence[CellResult], out: Path) -> list[Path]:
    """The thesis's Figs. 4.5-4.10 from the first seed of the matching cells, and the
    error-over-time comparisons (all kept seeds) of the S2, n = 3 cells."""
    from fleet_env.render.plots import draw_trajectories, plot_comparison
    found = {r.cell.key: r.records for r in results if r.records and r.cell.study == "main"}

    def record(scenario, n, dynamics, controller) -> EpisodeRecord | None:
        runs = found.get((scenario, n, dynamics, controller, (), "truth"))
        return runs[0] if runs else None

    written: list[Path] = []
    star = [record("thesis_s1", 3, "known", c) for c in ("pf_fbl", "pf_fbl_ff")]
    if all(star):
        fig, axes = _figure(2, 4, (14, 6.5))
        for row, rec in enumerate(star):
            for col, step in enumerate(_waypoint_steps(rec, S1_WAYPOINTS)):
                ax = axes[row, col]
                _draw_snapshots(ax, rec, [step])
                ax.set_title(f"{rec.label}: leader at ({rec.leader_position[step, 0]:.1f}, "
                             f"{rec.leader_position[step, 1]:.1f}), t = {rec.time[step]:.0f} s",
                             fontsize="small")
        fig.suptitle("Fig. 4.5: star formation (S1, n = 3, known dynamics)")
        _save(fig, out / "fig4_5_star_s1.png", written)
    for name, dynamics, controller, title in (
            ("fig4_6_fbl_known.png", "known", "pf_fbl",
             "Fig. 4.6: potential field + FBL (C1), known dynamics"),
            ("fig4_7_nn_unknown.png", "unknown", "nn_adaptive",
             "Fig. 4.7: potential field + NN (C2), unknown dynamics")):
        recs = [record("thesis_s2", n, dynamics, controller) for n in (3, 4, 5)]
        recs = [r for r in recs if r is not None]
        if not recs:
            continue
        fig, axes = _figure(len(recs), 2, (13, 3.6 * len(recs)))
        for row, rec in enumerate(recs):
            draw_trajectories(axes[row, 0], rec)
            axes[row, 0].set_title(f"S2, n = {rec.n_followers}: trajectories", fontsize="small")
            _draw_responses(axes[row, 1], rec)
            axes[row, 1].set_title(f"n = {rec.n_followers}: x/y responses", fontsize="small")
        fig.suptitle(title)
        _save(fig, out / name, written)
    pair = [record("thesis_s2", 3, "known", "pf_fbl"),
            record("thesis_s2", 3, "unknown", "nn_adaptive")]
    if all(pair):
        fig, axes = _figure(3, 2, (14, 10))
        for col, rec in enumerate(pair):
            steps = _waypoint_steps(rec, S2_WAYPOINTS)[::3]
            _draw_snapshots(axes[0, col], rec, steps)
            axes[0, col].set_title(f"{rec.label}, {'known' if col == 0 else 'unknown'} dynamics",
                                   fontsize="small")
            _draw_responses(axes[1, col], rec)
            axes[2, col].plot(rec.time, rec.fleet_rms("radius_error"), color="black", lw=1.0,
                              label="radius error RMS")
            axes[2, col].plot(rec.time, rec.fleet_rms("shape_error"), color="tab:red", lw=1.0,
                              label="shape error RMS")
            axes[2, col].set_yscale("log")
            axes[2, col].set_xlabel("t [s]")
            axes[2, col].set_ylabel("[m]")
            axes[2, col].legend(fontsize="small")
        fig.suptitle("Fig. 4.8: C1 on the known plant (left) vs C2 on the unknown plant "
                     "(right), S2, n = 3")
        _save(fig, out / "fig4_8_comparison.png", written)
    for name, rec, title in (
            ("fig4_9_map_fbl.png", pair[0], "Fig. 4.9: fleet map, C1 (FBL), known dynamics"),
            ("fig4_10_map_nn.png", pair[1], "Fig. 4.10: fleet map, C2 (NN), unknown dynamics")):
        if rec is None:
            continue
        fig, axes = _figure(1, 1, (12, 4.5))
        _draw_snapshots(axes[0, 0], rec, _waypoint_steps(rec, S2_WAYPOINTS))
        axes[0, 0].legend(fontsize="small", loc="upper right")
        fig.suptitle(title + " (formation at each of the 18 leader waypoints)")
        _save(fig, out / name, written)
    for dynamics in ("known", "unknown"):
        groups = {LABELS[c]: found.get(("thesis_s2", 3, dynamics, c, (), "truth"), [])
                  for c in LABELS}
        groups = {k: v for k, v in groups.items() if v}
        if groups:
            fig = plot_comparison(groups, metric="radius_error")
            fig.axes[0].set_yscale("log")
            fig.suptitle(f"S2, n = 3, {dynamics} dynamics: radius error and J_tau per controller")
            _save(fig, out / f"fig_errors_{dynamics}.png", written)
    return written


# ---------------------------------------------------------------------- driver
def check_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """Config overrides for every cell, validated before the first cell runs."""
    fixed = sorted(set(overrides) & CELL_FIELDS)
    if fixed:
        raise ValueError(f"config fields {fixed} are set by each cell of the reproduction")
    make_config(**overrides)
    return dict(overrides)


@dataclass
class Reproduction:
    """What :func:`run_reproduction` computed and wrote."""

    results: list[CellResult]
    written: list[Path]


def run_reproduction(out: str | Path = DEFAULT_OUT, *, quick: bool = False,
                     seeds: int | None = None, figures: bool = True,
                     config_overrides: dict[str, Any] | None = None,
                     progress: bool = True,
                     studies: Sequence[str] = STUDIES) -> Reproduction:
    """Run every cell of ``studies`` (``quick``: S2, n = 3 only, 2 seeds, main study only),
    write the tables and figures into ``out`` and return the per-cell results and the files.
    ``config_overrides`` are :class:`~fleet_env.config.FleetConfig` fields for every cell
    (e.g. a shorter hold for a smoke test)."""
    unknown = sorted(set(studies) - set(STUDIES))
    if unknown:
        raise ValueError(f"unknown studies {unknown}; choose from {STUDIES}")
    overrides = check_overrides(config_overrides or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_seeds = seeds if seeds is not None else (2 if quick else 20)
    seed_list = list(range(n_seeds))
    cells = main_cells(quick) + ([] if quick else study_cells())
    cells = [c for c in cells if c.study in studies]
    results = []
    with progress_bar(cells, enabled=progress, desc="cells", unit="cell") as bar:
        for cell in bar:
            bar.set_postfix_str(f"{PATHS[cell.scenario]} n={cell.n} {cell.dynamics} "
                                f"{cell.label}")
            results.append(run_cell(cell, seed_list, overrides))
    written = write_tables(results, out, n_seeds)
    if figures:
        written += write_figures(results, out)
    return Reproduction(results, written)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="small run: S2, n = 3, 2 seeds, no variant/bandwidth studies")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help="output folder (default: %(default)s)")
    parser.add_argument("--seeds", type=int_at_least(1), default=None, metavar="N",
                        help="seeds per cell (default 20; quick 2)")
    parser.add_argument("--no-figures", action="store_true", help="tables only")
    parser.add_argument("--studies", nargs="+", default=list(STUDIES), choices=STUDIES,
                        help="which tables to (re)compute (default: all)")
    add_config_overrides(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    with usage_errors("--set"):
        check_overrides(dict(args.overrides))
    done = run_reproduction(args.out, quick=args.quick, seeds=args.seeds,
                           figures=not args.no_figures, studies=args.studies,
                           config_overrides=dict(args.overrides),
                           progress=not args.no_progress)
    failed = [r.cell.label for r in done.results if r.failure and r.cell.study == "main"]
    print(f"{len(done.results)} cells" + (f"; diverged main cells: {failed}" if failed else ""))
    print_written(done.written)
    return 1 if failed else 0


JOB = Job(
    name="reproduce",
    summary="reproduce the thesis's results (tables, Figs. 4.5-4.10)",
    description=__doc__.split("\n\n")[0] + "\n\nS1/S2, n = 3-5, known/unknown dynamics, "
                "every reference controller, 20 seeds per cell, plus the C2 variant, "
                "bandwidth and SLAM-in-the-loop studies (about 10 min on 2 cores); --quick: "
                "S2, n = 3, 2 seeds (about 10 s).",
    examples=["{prog} --quick --out /tmp/quick",
              "{prog} --quick --set hold_time=3 --set leader_speed=1   # shorter episodes",
              "{prog} --studies main slam --seeds 10"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.evaluation.reports.reproduction"))
