"""``fleet-env demo``: one scenario, the thesis's reference controllers on the same seed.

Each controller is simulated once, through the ParallelEnv
(:func:`fleet_env.recording.record_episode`; for the filmed controller
:func:`fleet_env.render.video.record_video`, which grabs the frames of the same run), and
everything comes from that one :class:`~fleet_env.recording.EpisodeRecord`: its SPEC §7.3
metrics, its episode figure (with the leader's NEES and map) and the video. Then a
comparison figure and the metrics as markdown and CSV (the catalog's columns, one writer
with ``evaluate`` and ``reproduce``). From Python::

    from baselines.evaluation.reports.demo import run_demo
    result = run_demo(make_config(scenario="thesis_s1"), ["pf_fbl", "nn_adaptive"], seed=0,
                      out="out/demo")
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import fleet_env
from baselines.evaluation import catalog
from baselines.evaluation.catalog import headers, markdown_table, metric_cells
from baselines.evaluation.metrics import episode_metrics, summarize
from baselines.jobs import (
    Job,
    UsageError,
    add_config_overrides,
    int_at_least,
    positive_float,
    print_written,
    progress_bar,
    usage_errors,
)
from baselines.policies.registry import DESCRIPTIONS, LABELS, POLICIES, make_policy
from fleet_env.config import (
    DYNAMICS,
    LOCALIZATIONS,
    SCENARIOS,
    FleetConfig,
    make_config,
)
from fleet_env.recording import EpisodeRecord, record_episode

DEFAULT_OUT = Path("out") / "demo"      # relative to the working directory
QUICK_STEPS = 200                       # --quick: the first 10 s of the scenario
VIDEO_FORMATS = ("gif", "mp4")
VIDEO_DEFAULT = "pf_fbl_ff"             # the README's controller, when all of them run
# the terminal/markdown table: SPEC §7.3 accuracy in the moving window, settling, safety, effort
TABLE_KEYS = ("radius_rms_moving", "spacing_rms_moving", "shape_rms_moving", "settling_time",
              "min_distance_ff", "min_distance_fl", "effort")


@dataclass
class DemoResult:
    """What :func:`run_demo` computed and wrote: per controller name, the SPEC §7.3 metrics
    (name -> value) and the episode record (B = 1); ``table`` is the markdown metrics table."""

    config: FleetConfig
    seed: int
    metrics: dict[str, dict[str, float]]
    records: dict[str, EpisodeRecord]
    table: str
    written: list[Path]


def _summaries(metrics: Mapping[str, Mapping[str, float]]) -> dict[str, dict]:
    return {name: {k: summarize(np.array([v])) for k, v in values.items()}
            for name, values in metrics.items()}


def metrics_table(metrics: Mapping[str, Mapping[str, float]]) -> str:
    """Markdown table, one row per controller, of the :data:`TABLE_KEYS` metrics."""
    rows = [[f"{LABELS[name]} ({name})"] + metric_cells(summary, TABLE_KEYS)
            for name, summary in _summaries(metrics).items()]
    return markdown_table(["controller"] + headers(TABLE_KEYS), rows)


def write_metrics_markdown(metrics: Mapping[str, Mapping[str, float]], about: str,
                           path: Path) -> Path:
    """``metrics.md``: what ran (``about``), what the columns mean, the table."""
    path.write_text(
        f"# fleet-env demo: formation metrics\n\n{about}.\n\n"
        f"SPEC §7.3 metrics of one episode per controller: RMS errors over the followers in "
        f"the moving window (t_hold < t < T_end; – when the episode ends before it), "
        f"settling time t_s within the hold, the smallest follower-follower and "
        f"follower-leader distances, and the control effort J_τ = Σ_i ∫ ‖τ_i‖² dt. "
        f"Every metric is in metrics.csv.\n\n" + metrics_table(metrics) + "\n"
        + "".join(f"- `{name}`: {DESCRIPTIONS[name]}\n" for name in metrics))
    return path


def write_metrics_csv(metrics: Mapping[str, Mapping[str, float]], path: Path) -> Path:
    """Every SPEC §7.3 metric of every controller (SI units, one seed), one row each."""
    summaries = _summaries(metrics)
    return catalog.write_metrics_csv(path, [{"controller": n, "label": LABELS[n]}
                                            for n in metrics], list(summaries.values()))


def describe(config: FleetConfig, seed: int, steps: int) -> str:
    return (f"scenario {config.scenario}, n = {config.n_followers}, {config.dynamics} dynamics, "
            f"leader localization {config.localization}, seed {seed}, {steps} steps of "
            f"{config.control_dt:.2f} s ({steps * config.control_dt:.1f} s)")


def _video_env(config: FleetConfig, label: str):
    from fleet_env.render import RenderConfig
    return fleet_env.parallel_env(config=config, render_mode="rgb_array",
                                  render_config=RenderConfig(width=480, height=480,
                                                             controller_name=label))


def _check_choice(controllers: Sequence[str], video: str | None,
                  video_controller: str | None) -> tuple[list[str], str]:
    controllers = list(dict.fromkeys(controllers))
    unknown = [c for c in controllers if c not in POLICIES]
    if unknown or not controllers:
        raise ValueError(f"controllers must be a non-empty list of {list(POLICIES)}, "
                         f"got {controllers}")
    if video is not None and video not in VIDEO_FORMATS:
        raise ValueError(f"video must be None or one of {VIDEO_FORMATS}, got {video!r}")
    if video_controller is None:
        video_controller = VIDEO_DEFAULT if VIDEO_DEFAULT in controllers else controllers[0]
    if video is not None and video_controller not in controllers:
        raise ValueError(f"video_controller {video_controller!r} is not among the controllers "
                         f"{controllers}")
    return controllers, video_controller


def run_demo(config: FleetConfig, controllers: Sequence[str], seed: int, out: str | Path, *,
             video: str | None = "gif", video_controller: str | None = None,
             frame_every: int = 20, fps: float = 12.0, progress: bool = True) -> DemoResult:
    """Run ``controllers`` (reference policy names) on ``config`` with ``seed``, one episode
    each, and write into ``out``: ``metrics.md``, ``metrics.csv``, ``episode_<name>.png``
    per controller, ``comparison.png`` and, unless ``video`` is None, ``<name>.gif``/``.mp4``
    of ``video_controller`` (default: ``pf_fbl_ff`` if it runs, else the first controller),
    one frame every ``frame_every`` steps played at ``fps``."""
    from fleet_env.render.plots import plot_comparison, plot_episode, save_figure
    from fleet_env.render.video import record_video

    controllers, video_controller = _check_choice(controllers, video, video_controller)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = fleet_env.parallel_env(config=config)
    records: dict[str, EpisodeRecord] = {}
    figures: list[Path] = []
    videos: list[Path] = []
    with progress_bar(controllers, enabled=progress, desc="controllers", unit="run") as bar:
        for name in bar:
            label, policy = LABELS[name], make_policy(name, config)
            if video is not None and name == video_controller:
                bar.set_postfix_str(f"{label}: episode + {video} video")
                path, records[name] = record_video(
                    _video_env(config, f"{label} ({name})"), policy, out / f"{name}.{video}",
                    seed, fps=fps, frame_every=frame_every, label=label)
                videos.append(path)
            else:
                bar.set_postfix_str(f"{label}: episode")
                records[name] = record_episode(env, policy, seed, label=label)
            figures.append(save_figure(plot_episode(records[name]),
                                       out / f"episode_{name}.png", dpi=80))
    metrics = {name: {k: float(v[0]) for k, v in episode_metrics(r).items()}
               for name, r in records.items()}
    about = describe(config, seed, records[controllers[0]].n_steps)
    comparison = plot_comparison({LABELS[n]: r for n, r in records.items()},
                                 metric="shape_error")
    comparison.suptitle(about, fontsize="small")
    figures.insert(0, save_figure(comparison, out / "comparison.png", dpi=80))
    tables = [write_metrics_markdown(metrics, about, out / "metrics.md"),
              write_metrics_csv(metrics, out / "metrics.csv")]
    return DemoResult(config, seed, metrics, records, metrics_table(metrics),
                      tables + figures + videos)


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=SCENARIOS, default="thesis_s2",
                        help="leader path (default: %(default)s)")
    parser.add_argument("-n", "--n-followers", type=int_at_least(2), default=3, metavar="N",
                        help="number of followers, >= 2 (default: %(default)s)")
    parser.add_argument("--dynamics", choices=DYNAMICS, default="known",
                        help="the followers' plant (default: %(default)s)")
    parser.add_argument("--localization", choices=LOCALIZATIONS, default="ekf_slam",
                        help="how the followers see the leader (default: %(default)s)")
    parser.add_argument("--controller", choices=("all",) + POLICIES, default="all",
                        help="reference controller, or all of them on the same seed "
                             "(default: %(default)s)")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="episode seed, >= 0 (default: %(default)s)")
    parser.add_argument("--max-cycles", type=int_at_least(1), default=None, metavar="STEPS",
                        help="stop the episode after STEPS control steps (0.05 s each) "
                             "(default: the whole scenario)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a check that everything runs: the first {QUICK_STEPS} steps "
                             f"(--max-cycles {QUICK_STEPS} unless given)")
    add_config_overrides(parser)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help="output folder (default: %(default)s)")
    video = parser.add_argument_group("video")
    video.add_argument("--no-video", action="store_true", help="write no video")
    video.add_argument("--video-format", choices=VIDEO_FORMATS, default="gif",
                       help="GIF (pillow) or MP4 (ffmpeg) (default: %(default)s)")
    video.add_argument("--video-controller", choices=POLICIES, default=None,
                       help=f"the controller to film (default: --controller, or "
                            f"{VIDEO_DEFAULT} with all)")
    video.add_argument("--frame-every", type=int_at_least(1), default=20, metavar="STEPS",
                       help="one frame every STEPS steps (default %(default)s: one per "
                            "simulated second)")
    video.add_argument("--fps", type=positive_float, default=12.0,
                       help="frames per second of the video (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


# config fields with an option of their own (``--set`` must not contradict them)
OPTION_FIELDS = {"scenario": "--scenario", "n_followers": "--n-followers",
                 "dynamics": "--dynamics", "localization": "--localization",
                 "max_cycles": "--max-cycles"}


def run(args: argparse.Namespace) -> int:
    overrides = dict(args.overrides)
    own = [OPTION_FIELDS[k] for k in overrides if k in OPTION_FIELDS]
    if own:
        raise UsageError(f"argument --set: use {', '.join(own)} for these fields")
    with usage_errors("--set"):
        config = make_config(**overrides)
    max_cycles = QUICK_STEPS if args.quick and args.max_cycles is None else args.max_cycles
    with usage_errors():
        config = make_config(config, scenario=args.scenario, n_followers=args.n_followers,
                             dynamics=args.dynamics, localization=args.localization,
                             max_cycles=max_cycles)
    controllers = list(POLICIES) if args.controller == "all" else [args.controller]
    if args.video_controller is not None and args.video_controller not in controllers:
        raise UsageError(f"argument --video-controller: {args.video_controller!r} does not "
                         f"run; choose one of {controllers} or --controller all")
    result = run_demo(config, controllers, args.seed, args.out,
                      video=None if args.no_video else args.video_format,
                      video_controller=args.video_controller, frame_every=args.frame_every,
                      fps=args.fps, progress=not args.no_progress)
    steps = next(iter(result.records.values())).n_steps
    print(f"\n{describe(config, args.seed, steps)}\n")
    print(result.table)
    print_written(result.written)
    return 0


JOB = Job(
    name="demo",
    summary="reference controllers on one scenario: metrics, plots, video",
    description="Run a scenario with the thesis's reference controllers on the same seed: "
                "print the formation metrics (SPEC §7.3: radius, spacing and shape RMS in the "
                "moving window, settling time, minimum distances, effort) and write them as "
                "markdown and CSV, an episode figure per controller, a comparison figure and "
                "a video of one controller.\n\nControllers: "
                + "; ".join(f"{name}: {DESCRIPTIONS[name]}" for name in POLICIES) + ".",
    examples=["{prog}                                   # thesis S2, n = 3, every controller",
              "{prog} --scenario thesis_s1 -n 4 --dynamics unknown --controller nn_adaptive",
              "{prog} --localization truth --video-format mp4 --out out/s2_truth",
              "{prog} --max-cycles 100 --no-video       # a 5 s smoke run",
              "{prog} --quick --out /tmp/demo           # every output of a 10 s run"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.evaluation.reports.demo"))
