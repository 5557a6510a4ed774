"""Reproduce the thesis's formation results (Ch. 4.7-4.8, Figs. 4.5-4.10) with numbers.

Runs S1 and S2 with n = 3, 4, 5 followers, known and unknown dynamics (SPEC §1.4), and every
reference controller (C1 ``pf_fbl``, C1-FF ``pf_fbl_ff``, C2 ``nn_adaptive``, C2-PD
``nn_pd``), 20 seeds per cell in one batched rollout; plus three studies on S2, n = 3: the
reference-model variant of C2 (hybrid/closed/open, SPEC §6.4) and the inner/outer bandwidth
rule on the unknown plant, and the leader's EKF-SLAM in the loop (SPEC §5.6). Each report is
a declared :class:`Study` (cases x controllers with their gain overrides), run as one
:func:`baselines.evaluation.harness.evaluate` and printed through the metric catalog
(:mod:`baselines.evaluation.catalog`). Writes to ``--out``:

* ``metrics.md`` / ``metrics.csv``: SPEC §7.3 metrics, mean and 95 % interval per cell;
* ``variants.md``, ``bandwidth.md``, ``slam.md`` (+ CSV): the studies;
* ``fig4_5_star_s1.png`` ... ``fig4_10_map_nn.png``, ``fig_errors_*.png``: the figures.

Usage::

    fleet-env reproduce --quick --out /tmp/quick      # S2, n = 3, 2 seeds (out/reproduce)
    python benchmarks/reproduce_thesis.py              # full run into benchmarks/results
                                                       # (about 10 min on 2 cores)

or, from Python, ``run_reproduction(out_dir, quick=True)``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluation.catalog import (
    headers,
    markdown_table,
    metric_cells,
    write_metrics_csv,
)
from baselines.evaluation.harness import Case, Evaluation, Result, evaluate
from baselines.jobs import (
    Job,
    add_config_overrides,
    int_at_least,
    print_written,
    progress_bar,
    usage_errors,
)
from baselines.policies.neural_adaptive import NeuralAdaptivePolicy
from baselines.policies.protocol import EnvSpec, Policy
from baselines.policies.registry import LABELS, make_policy
from fleet_env.config import FleetConfig, make_config
from fleet_env.control import NeuralGains, ReferenceGains
from fleet_env.formation import angular_order
from fleet_env.recording import EpisodeRecord
from fleet_env.scenarios import S1_WAYPOINTS, S2_WAYPOINTS

PATHS = {"thesis_s1": "S1", "thesis_s2": "S2"}
DEFAULT_OUT = Path("out") / "reproduce"   # relative to the working directory
RECORDS_PER_CELL = 5   # episodes kept for the figures (the first seeds)

# the metric columns (catalog keys) of the markdown tables
ACCURACY = ("radius_rms_hold", "radius_rms_moving", "radius_rms_tail", "spacing_rms_moving",
            "shape_rms_hold", "shape_rms_moving", "shape_rms_tail", "settling_time")
EFFORT = ("min_distance_ff", "min_distance_fl", "effort", "peak_torque", "torque_variation",
          "saturation", "lyapunov_rise_hold", "lyapunov_rise_hold_after_start", "w_rise",
          "nn_tracking_rms_moving", "max_output_weight_norm", "max_hidden_weight_norm")
STUDY = ("radius_rms_moving", "spacing_rms_moving", "shape_rms_moving", "settling_time",
         "effort", "peak_torque", "nn_tracking_rms_moving", "max_output_weight_norm")
SLAM_COLUMNS = STUDY[:5] + ("torque_variation", "peak_torque")
CELL_FIELDS = {"n_followers", "scenario", "dynamics", "localization"}   # set by each case
_REFERENCE_FIELDS = {"center_gain", "agent_gain", "damping", "mass", "feedforward", "variant"}


@dataclass(frozen=True)
class Controller:
    """A declared controller of a study: a reference policy and its gain overrides;
    ``check_bandwidth=False`` builds C2 below the SPEC §6.4 bandwidth rule on purpose."""

    name: str
    overrides: tuple[tuple[str, Any], ...] = ()
    check_bandwidth: bool = True

    @property
    def label(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in self.overrides)
        return f"{LABELS[self.name]} ({extra})" if extra else LABELS[self.name]

    def make(self, config: FleetConfig) -> Policy:
        overrides = dict(self.overrides)
        if self.check_bandwidth:
            return make_policy(self.name, config, **overrides)
        reference = ReferenceGains(**{k: v for k, v in overrides.items()
                                      if k in _REFERENCE_FIELDS})
        neural = NeuralGains(**{k: v for k, v in overrides.items()
                                if k not in _REFERENCE_FIELDS})
        return NeuralAdaptivePolicy(EnvSpec.from_env(config), reference, neural,
                                    enforce_bandwidth=False)


@dataclass(frozen=True)
class Study:
    """One report: :func:`~baselines.evaluation.harness.evaluate` of ``controllers`` over
    ``cases``, written as ``<name>.md`` (one table per ``sections`` entry: title, metric
    keys) and ``<name>.csv``; ``ratio`` adds the lambda_in/omega_o column."""

    name: str
    title: str
    intro: str
    cases: tuple[Case, ...]
    controllers: tuple[Controller, ...]
    sections: tuple[tuple[str, tuple[str, ...]], ...]
    ratio: bool = False

    def controller(self, label: str) -> Controller:
        return next(c for c in self.controllers if c.label == label)


def _case(scenario: str, n: int, dynamics: str, localization: str = "truth") -> Case:
    # SPEC §7.4's setting is the truth; the "slam" study uses "ekf_slam"
    return Case(scenario, dynamics, n, (("localization", localization),))


def main_study(quick: bool) -> Study:
    scenarios = ["thesis_s2"] if quick else list(PATHS)
    sizes = [3] if quick else [3, 4, 5]
    return Study("metrics", "Thesis reproduction: metrics per cell", "",
                 tuple(_case(s, n, dyn) for s in scenarios for n in sizes
                       for dyn in ("known", "unknown")),
                 tuple(Controller(c) for c in LABELS),
                 (("Formation accuracy", ACCURACY),
                  ("Safety, effort, Lyapunov trace, NN", EFFORT)))


_S2_UNKNOWN = "S2, n = 3, unknown dynamics. "
_SLAM_NOTE = ("S2, n = 3. The followers see the leader's EKF-SLAM estimate "
              "(localization=\"ekf_slam\": nearest-neighbour association, pooled "
              "realisations, SPEC §5.6) instead of the truth used everywhere else. As in "
              "every table, errors are about the *true* leader x_c (SPEC §7.3), so they "
              "include the estimate's own error (it drifts to 0.1-0.2 m over the path); "
              "compare with the S2, n = 3 rows of metrics.md. ")


def study_list(quick: bool) -> list[Study]:
    """Every report: the main table (S1/S2, n = 3-5), then (unless ``quick``) the C2
    variants, the bandwidth sweep and the SLAM-in-the-loop study."""
    if quick:
        return [main_study(True)]
    variants = [Controller(c, (("variant", v),)) for v in ("hybrid", "closed", "open")
                for c in ("nn_adaptive", "nn_pd")]
    variants.append(Controller("nn_adaptive", (("feedforward", False),)))
    sweep = [(("center_gain", 10.0),), (("center_gain", 13.0),), (("center_gain", 15.0),),
             (("center_gain", 20.0),), (("center_gain", 40.0),),
             (("center_gain", 40.0), ("error_gain", (80.0, 80.0)), ("error_slope", 4.0)),
             (("error_gain", (10.0, 5.0)), ("error_slope", 1.0))]
    bandwidth = [Controller("nn_adaptive", (("variant", v),) + gains, check_bandwidth=False)
                 for v in ("closed", "hybrid") for gains in sweep]
    s2 = (_case("thesis_s2", 3, "unknown"),)
    return [main_study(False),
            Study("variants", "C2 reference-model variants (SPEC §6.4)", _S2_UNKNOWN, s2,
                  tuple(variants), (("", STUDY),), ratio=True),
            Study("bandwidth", "Inner/outer bandwidth rule (SPEC §6.4), C2", _S2_UNKNOWN, s2,
                  tuple(bandwidth), (("", STUDY),), ratio=True),
            Study("slam", "Leader EKF-SLAM in the loop (SPEC §5.6)", _SLAM_NOTE,
                  tuple(_case("thesis_s2", 3, dyn, "ekf_slam") for dyn in ("known", "unknown")),
                  tuple(Controller(c) for c in LABELS), (("", SLAM_COLUMNS),))]


STUDIES = ("main", "variants", "bandwidth", "slam")   # --studies names (main: metrics.md)


def _study_key(study: Study) -> str:
    return "main" if study.name == "metrics" else study.name


# ---------------------------------------------------------------------- tables
def _rows(study: Study, evaluation: Evaluation) -> list[tuple[Case, Controller, Result]]:
    return [(case, study.controller(label), evaluation.result(case, label))
            for case in evaluation.cases for label in evaluation.policies]


def study_table(study: Study, evaluation: Evaluation, keys: Sequence[str]) -> str:
    """One markdown table of a study: path, n, plant, controller (, ratio), then ``keys``."""
    header = ["path", "n", "plant", "controller"] + (["λ_in/ω_o"] if study.ratio else [])
    rows = []
    for case, controller, result in _rows(study, evaluation):
        row = [PATHS[case.scenario], str(case.n_followers), case.dynamics, controller.label]
        if study.ratio:
            row.append(f"{result.bandwidth_ratio:.2f}")
        rows.append(row + metric_cells(result.summary, keys, result.failure))
    return markdown_table(header + headers(keys), rows)


def write_study(study: Study, evaluation: Evaluation, out: Path) -> list[Path]:
    """``<name>.md`` and ``<name>.csv`` of one study."""
    seeds = len(evaluation.seeds)
    note = (f"Mean ± half-width of the 95 % Student-t interval over {seeds} seeds (start "
            f"jitter, disturbance noise, NN initialisation); a count (k/{seeds}) means only k "
            f"runs had a finite value (t_s: settled within the hold). Errors are RMS over "
            f"followers and the window; the metrics are those of SPEC §7.3, computed every "
            f"control step (0.05 s).\n\n")
    text = f"# {study.title}\n\n{study.intro}" + note
    for i, (title, keys) in enumerate(study.sections):
        if title:
            text += ("\n" if i else "") + f"## {title}\n\n"
        text += study_table(study, evaluation, keys)
    md = out / f"{study.name}.md"
    md.write_text(text)
    rows = _rows(study, evaluation)
    labels = [{"study": _study_key(study), "path": PATHS[case.scenario],
               "n": case.n_followers, "plant": case.dynamics,
               "controller": LABELS[controller.name],
               "overrides": ";".join(f"{k}={v}" for k, v in controller.overrides),
               "bandwidth_ratio": f"{result.bandwidth_ratio:.4g}", "failure": result.failure}
              for case, controller, result in rows]
    csv_path = write_metrics_csv(out / f"{study.name}.csv", labels,
                                 [result.summary for *_, result in rows])
    return [md, csv_path]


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
    """Leader path, follower trails, and the formation polygon at the given steps (the
    record's first episode)."""
    from fleet_env.render.plots import FOLLOWER_COLORS
    states = record.follower_states[0]
    ax.plot(*record.leader_position.T, color="black", lw=1.0, label="leader path")
    last = max(steps)
    for i in range(record.n_followers):
        color = FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]
        if trails:
            ax.plot(*states[: last + 1, i, :2].T, color=color, lw=0.7, label=record.agents[i])
    for k in steps:
        points = states[k, :, :2]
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
    """x(t) (solid) and y(t) (dashed) of the followers and the leader (black), first episode."""
    from fleet_env.render.plots import FOLLOWER_COLORS
    states = record.follower_states[0]
    ax.plot(record.time, record.leader_position[:, 0], color="black", lw=1.2, label="leader x")
    ax.plot(record.time, record.leader_position[:, 1], color="black", lw=1.2, ls="--",
            label="leader y")
    for i in range(record.n_followers):
        color = FOLLOWER_COLORS[i % len(FOLLOWER_COLORS)]
        ax.plot(record.time, states[:, i, 0], color=color, lw=0.8)
        ax.plot(record.time, states[:, i, 1], color=color, lw=0.8, ls="--")
    ax.axvline(record.hold_time, color="0.6", lw=0.6)
    ax.axvline(record.moving_end, color="0.6", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("x (solid), y (dashed) [m]")


def _save(fig, path: Path, written: list[Path]) -> None:
    fig.savefig(path, dpi=80)
    written.append(path)


Records = Callable[[str, int, str, str], EpisodeRecord | None]


def _fig_star(record: Records, out: Path, written: list[Path]) -> None:
    """Fig. 4.5: C1 and C1-FF on S1 at the four waypoints."""
    star = [record("thesis_s1", 3, "known", c) for c in ("pf_fbl", "pf_fbl_ff")]
    if not all(star):
        return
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


def _fig_sizes(record: Records, out: Path, written: list[Path]) -> None:
    """Figs. 4.6 and 4.7: trajectories and x/y responses for n = 3, 4, 5 on S2."""
    from fleet_env.render.plots import draw_trajectories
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


def _fig_known_vs_unknown(pair: list[EpisodeRecord], out: Path, written: list[Path]) -> None:
    """Fig. 4.8: C1 on the known plant against C2 on the unknown plant, S2, n = 3."""
    fig, axes = _figure(3, 2, (14, 10))
    for col, rec in enumerate(pair):
        steps = _waypoint_steps(rec, S2_WAYPOINTS)[::3]
        _draw_snapshots(axes[0, col], rec, steps)
        axes[0, col].set_title(f"{rec.label}, {'known' if col == 0 else 'unknown'} dynamics",
                               fontsize="small")
        _draw_responses(axes[1, col], rec)
        axes[2, col].plot(rec.time, rec.fleet_rms("radius_error")[0], color="black", lw=1.0,
                          label="radius error RMS")
        axes[2, col].plot(rec.time, rec.fleet_rms("shape_error")[0], color="tab:red", lw=1.0,
                          label="shape error RMS")
        axes[2, col].set_yscale("log")
        axes[2, col].set_xlabel("t [s]")
        axes[2, col].set_ylabel("[m]")
        axes[2, col].legend(fontsize="small")
    fig.suptitle("Fig. 4.8: C1 on the known plant (left) vs C2 on the unknown plant "
                 "(right), S2, n = 3")
    _save(fig, out / "fig4_8_comparison.png", written)


def _fig_maps(pair: list[EpisodeRecord | None], out: Path, written: list[Path]) -> None:
    """Figs. 4.9 and 4.10: the formation at each of the 18 leader waypoints of S2."""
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


def write_figures(main: Evaluation, out: Path) -> list[Path]:
    """The thesis's Figs. 4.5-4.10 from the first seed of the matching cells of the main
    study, and the error-over-time comparisons (all kept seeds) of its S2, n = 3 cells."""
    from fleet_env.render.plots import plot_comparison
    found = {(case.scenario, case.n_followers, case.dynamics, controller): result.record
             for (case, label), result in main.results.items() if result.record is not None
             for controller in LABELS if LABELS[controller] == label}

    def record(scenario: str, n: int, dynamics: str, controller: str) -> EpisodeRecord | None:
        kept = found.get((scenario, n, dynamics, controller))
        return None if kept is None else kept.episode(0)

    written: list[Path] = []
    _fig_star(record, out, written)
    _fig_sizes(record, out, written)
    pair = [record("thesis_s2", 3, "known", "pf_fbl"),
            record("thesis_s2", 3, "unknown", "nn_adaptive")]
    if all(pair):
        _fig_known_vs_unknown(pair, out, written)
    _fig_maps(pair, out, written)
    for dynamics in ("known", "unknown"):
        groups = {LABELS[c]: found[("thesis_s2", 3, dynamics, c)] for c in LABELS
                  if ("thesis_s2", 3, dynamics, c) in found}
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
    """What :func:`run_reproduction` computed and wrote: per study (``STUDIES`` name) its
    :class:`~baselines.evaluation.harness.Evaluation`."""

    evaluations: dict[str, Evaluation]
    written: list[Path]

    def failed(self, study: str = "main") -> list[str]:
        """The labels of the study's diverged cells."""
        evaluation = self.evaluations.get(study)
        return [] if evaluation is None else [
            f"{case.label}: {label}" for (case, label), r in evaluation.results.items()
            if r.failure]


def run_reproduction(out: str | Path = DEFAULT_OUT, *, quick: bool = False,
                     seeds: int | None = None, figures: bool = True,
                     config_overrides: dict[str, Any] | None = None,
                     progress: bool = True,
                     studies: Sequence[str] = STUDIES) -> Reproduction:
    """Run every declared study of ``studies`` (``quick``: S2, n = 3 only, 2 seeds, main
    study only) as one :func:`~baselines.evaluation.harness.evaluate` each, write the tables
    and figures into ``out`` and return the evaluations and the files.
    ``config_overrides`` are :class:`~fleet_env.config.FleetConfig` fields for every cell
    (e.g. a shorter hold for a smoke test)."""
    unknown = sorted(set(studies) - set(STUDIES))
    if unknown:
        raise ValueError(f"unknown studies {unknown}; choose from {STUDIES}")
    overrides = check_overrides(config_overrides or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_seeds = seeds if seeds is not None else (2 if quick else 20)
    chosen = [s for s in study_list(quick) if _study_key(s) in studies]
    evaluations: dict[str, Evaluation] = {}
    written: list[Path] = []
    total = sum(len(s.cases) * len(s.controllers) for s in chosen)
    with progress_bar(total=total, enabled=progress, desc="cells", unit="cell") as bar:
        def tick(case: Case, label: str) -> None:
            bar.set_postfix_str(f"{PATHS[case.scenario]} n={case.n_followers} "
                                f"{case.dynamics} {label}")
            bar.update()

        for study in chosen:
            evaluation = evaluate({c.label: c.make for c in study.controllers},
                                  cases=study.cases, seeds=range(n_seeds),
                                  keep_records=RECORDS_PER_CELL if study.name == "metrics"
                                  else 0, progress=tick,
                                  # the published tables' leader SLAM pool (seed 0): a
                                  # reproduction trains nothing, so no realisation leaks
                                  slam_seed=None, **overrides)
            evaluations[_study_key(study)] = evaluation
            written += write_study(study, evaluation, out)
    if figures and "main" in evaluations:
        written += write_figures(evaluations["main"], out)
    return Reproduction(evaluations, written)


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
    failed = done.failed("main")
    cells = sum(len(e.results) for e in done.evaluations.values())
    print(f"{cells} cells" + (f"; diverged main cells: {failed}" if failed else ""))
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
