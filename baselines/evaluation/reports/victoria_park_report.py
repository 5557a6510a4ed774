"""Victoria Park benchmark: EKF-SLAM over the whole 26-minute run, scored against GPS.

Usage::

    fleet-env slam                                     # report and map figure into out/slam
    fleet-env slam --duration 120                      # the first two minutes only
    python benchmarks/victoria_park.py                 # the same into benchmarks/results
    python benchmarks/victoria_park.py --trajectory traj.csv  # also t,x,y of the laser point
    python benchmarks/victoria_park.py --sensitivity   # also re-run the one-at-a-time sensitivity table

Inputs are odometry, the pre-extracted tree detections (``derived/``) and the vehicle constants;
GPS is used to score, and once to orient the start (``initial_heading_from_gps``). The data set
is found by :func:`fleet_env.datasets.dataset_dir` (``FLEET_ENV_DATA_DIR``, ``../shared/data``,
the user cache filled by ``fleet-env data fetch victoria_park``) or ``--data``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

# One BLAS thread: the per-scan products (≤ 1,200²) gain nothing from a second thread, and on a
# shared 2-core machine OpenBLAS's spinning threads slow the run several-fold. Override from outside.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from baselines.jobs import Job, UsageError, positive_float, print_written, progress_bar  # noqa: E402
from fleet_env.datasets import DATA_DIR_ENV, DatasetNotFoundError  # noqa: E402
from fleet_env.slam.association import AssociationConfig  # noqa: E402
from fleet_env.slam.victoria_park import (  # noqa: E402
    GpsScore,
    VictoriaParkConfig,
    VictoriaParkData,
    VictoriaParkRun,
    initial_heading_from_gps,
    load_victoria_park,
    run_victoria_park,
    score_against_gps,
)

DEFAULT_OUT = Path("out") / "slam"   # relative to the working directory
FIGURE, REPORT = "victoria_park_map.png", "victoria_park.md"
LOOP_T = 1375.0  # [s] where the reference implementation starts to drift (final loop)
REFERENCE = "public Octave EKF-SLAM on the same detections, this machine: 409 s, 3.24 m RMS (1.90 m up to 1375 s)"

#: Parameters varied one at a time around the default in ``--sensitivity``.
SENSITIVITY: dict[str, dict] = {
    "sigma_speed 0.25 m/s": dict(sigma_speed=0.25),
    "sigma_speed 1.0 m/s": dict(sigma_speed=1.0),
    "sigma_steer 1°": dict(sigma_steer=math.radians(1.0)),
    "sigma_steer 4°": dict(sigma_steer=math.radians(4.0)),
    "sigma_range 0.25 m": dict(sigma_range=0.25),
    "sigma_range 1.0 m": dict(sigma_range=1.0),
    "sigma_bearing 1°": dict(sigma_bearing=math.radians(1.0)),
    "sigma_bearing 4°": dict(sigma_bearing=math.radians(4.0)),
    "no model noise": dict(model_noise=(0.0, 0.0, 0.0)),
    "model noise ×2": "double_model_noise",
    "max_range 40 m": dict(max_range=40.0),
    "no tentative pruning": dict(gates=AssociationConfig(probation_scans=0)),
    "initial heading 36.0°": dict(initial_heading=math.radians(36.0)),
    "initial heading 35.5°": dict(initial_heading=math.radians(35.5)),
    "initial heading 37.0°": dict(initial_heading=math.radians(37.0)),
}


def _score_line(name: str, run: VictoriaParkRun, score: GpsScore) -> str:
    return (
        f"| {name} | {score.rms:.2f} | {score.max:.2f} | {score.rms_between(stop=LOOP_T):.2f} | "
        f"{score.rms_between(start=LOOP_T):.2f} | {score.aligned_rms:.2f} | {run.landmarks.shape[0]} | {run.wall_time:.1f} |"
    )


def _sensitivity(data: VictoriaParkData, base: VictoriaParkConfig, progress: bool) -> list[str]:
    lines = []
    with progress_bar(SENSITIVITY.items(), enabled=progress, desc="sensitivity", unit="run") as bar:
        for name, change in bar:
            bar.set_postfix_str(name)
            if change == "double_model_noise":
                change = dict(model_noise=tuple(2 * v for v in base.model_noise))
            cfg = dataclasses.replace(base, **change)
            run = run_victoria_park(data, cfg)
            lines.append(_score_line(name, run, score_against_gps(run, data)))
    return lines


def first_seconds(data: VictoriaParkData, seconds: float) -> VictoriaParkData:
    """The first ``seconds`` [s] of the run: odometry and scans up to then (the GPS fixes are
    kept; scoring uses only those inside the estimate's time span)."""
    end = data.odo_time[0] + seconds
    odo = data.odo_time <= end
    scans = data.scan_time <= end
    return dataclasses.replace(data, odo_time=data.odo_time[odo], odometry=data.odometry[odo],
                               scan_time=data.scan_time[scans],
                               scans=[z for z, keep in zip(data.scans, scans) if keep])


def _figure(path: Path, run: VictoriaParkRun, dr: VictoriaParkRun, data: VictoriaParkData, score: GpsScore) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(15, 7), gridspec_kw={"width_ratios": [1.6, 1]})
    ax.plot(data.gps[:, 0], data.gps[:, 1], ".", ms=1.5, color="0.6", label="GPS (scoring only)")
    ax.plot(dr.poses[:, 0], dr.poses[:, 1], "-", lw=0.6, color="tab:orange", alpha=0.7, label="dead reckoning")
    ax.plot(run.poses[:, 0], run.poses[:, 1], "-", lw=0.9, color="tab:blue", label="EKF-SLAM (laser point)")
    ax.plot(run.landmarks[:, 0], run.landmarks[:, 1], "+", ms=4, color="tab:green", label=f"trees ({run.landmarks.shape[0]})")
    ax.plot(*run.poses[0, :2], "ko", ms=6, label="start")
    pad = 25.0
    lo = run.poses[:, :2].min(axis=0) - pad  # GPS spikes (one at x = -254 m) would squash the plot
    hi = run.poses[:, :2].max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("Victoria Park: EKF-SLAM map in the GPS frame")
    ax.legend(loc="lower left", fontsize=8, markerscale=1.5)
    ax_err.plot(score.times - score.times[0], score.errors, ".", ms=1.5)
    ax_err.axvline(LOOP_T - score.times[0], color="0.5", ls="--", lw=0.8)
    ax_err.set_xlabel("time since first fix [s]")
    ax_err.set_ylabel("position error vs GPS [m]")
    ax_err.set_title(f"RMS {score.rms:.2f} m, max {score.max:.2f} m ({score.n_spikes} GPS spikes removed)")
    ax_err.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=None, metavar="DIR",
                        help=f"the victoria_park data folder (default: victoria_park in "
                             f"${DATA_DIR_ENV}, else ../shared/data next to the repository, "
                             f"else the user cache: fleet-env data fetch victoria_park)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help="folder of the report and the map figure (default: %(default)s)")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                        help="use only the first SECONDS of the 1,550 s run (a quick look)")
    parser.add_argument("--trajectory", type=Path, default=None, metavar="CSV",
                        help="also write the estimated trajectory as CSV t,x,y (GPS frame)")
    parser.add_argument("--leader-path", type=Path, default=None, metavar="CSV",
                        help="write the trajectory at 1 Hz as CSV t,x,y (t from the run's "
                             "start): the package data fleet_env/paths/victoria_park_path.csv "
                             "of the victoria_park scenario")
    parser.add_argument("--figure", type=Path, default=None, metavar="PNG",
                        help="map figure path (default: DIR/" + FIGURE + ")")
    parser.add_argument("--report", type=Path, default=None, metavar="MD",
                        help="report path (default: DIR/" + REPORT + ")")
    parser.add_argument("--no-figure", action="store_true", help="no map figure")
    parser.add_argument("--no-report", action="store_true", help="no markdown report")
    parser.add_argument("--sensitivity", action="store_true",
                        help="re-run the one-at-a-time sensitivity table (~15 runs)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def load_data(folder: Path | None) -> VictoriaParkData:
    """The data set, or a :class:`UsageError` that says where it was looked for and how to
    get it or point at it."""
    try:
        return load_victoria_park(folder)
    except DatasetNotFoundError as exc:
        raise UsageError(f"the Victoria Park data set is not available: {exc}; or pass "
                         f"--data DIR") from None
    except FileNotFoundError as exc:
        reason = "no such folder" if not folder.is_dir() else str(exc)
        raise UsageError(f"the Victoria Park data set is not available at {folder} ({reason}); "
                         f"pass --data DIR with the folder that holds its files") from None


def _run_stages(data, progress: bool):
    """Initial heading from GPS, dead reckoning and EKF-SLAM over ``data``."""
    with progress_bar(total=3, enabled=progress, desc="Victoria Park", unit="stage") as bar:
        bar.set_postfix_str("initial heading from GPS")
        t0 = time.perf_counter()
        heading = initial_heading_from_gps(data)
        heading_time = time.perf_counter() - t0
        config = VictoriaParkConfig(initial_heading=heading)
        bar.update()
        bar.set_postfix_str("dead reckoning")
        dr = run_victoria_park(data, config, use_laser=False)
        bar.update()
        bar.set_postfix_str("EKF-SLAM")
        slam = run_victoria_park(data, config)
        bar.update()
    return heading, heading_time, config, dr, slam


def _summary_rows(data, run, dr, score, heading: float, heading_time: float
                  ) -> list[tuple[str, str]]:
    """The report's (quantity, value) rows, printed and written."""
    raw = score_against_gps(run, data, reject_spikes=False)
    dr_score = score_against_gps(dr, data)
    worst = int(np.argmax(score.errors))
    minutes = (run.times[-1] - run.times[0]) / 60.0
    rows = [
        ("initial heading (aligned first 30 m with GPS)", f"{math.degrees(heading):.2f}°"),
        ("RMS error vs GPS (GPS frame, no alignment)", f"{score.rms:.2f} m"),
        ("max error vs GPS", f"{score.max:.2f} m at t = {score.times[worst]:.1f} s"),
    ]
    if run.times[-1] > LOOP_T:                   # the run reaches the final loop
        rows.append((f"RMS up to t = {LOOP_T:.0f} s / after (final loop)",
                     f"{score.rms_between(stop=LOOP_T):.2f} m / "
                     f"{score.rms_between(start=LOOP_T):.2f} m"))
    rows += [
        ("95th percentile of the error", f"{np.percentile(score.errors, 95):.2f} m"),
        ("RMS after best rigid alignment (for reference)", f"{score.aligned_rms:.2f} m"),
        ("RMS with every GPS fix (no spike removal)", f"{raw.rms:.2f} m"),
        ("GPS fixes compared / spikes removed", f"{score.times.size} / {score.n_spikes}"),
        ("dead-reckoning RMS / max vs GPS", f"{dr_score.rms:.1f} m / {dr_score.max:.1f} m"),
        ("landmarks (trees) in the final map", f"{run.landmarks.shape[0]}"),
        ("scans used (with ≥ 1 detection) of all", f"{run.n_scans} of {len(data.scans)}"),
        ("detections associated / new / not used",
         f"{run.n_associated} / {run.n_new} / {run.n_rejected}"),
        (f"wall time of the SLAM run ({minutes:.0f} min of data)",
         f"{run.wall_time:.1f} s (+ {heading_time:.1f} s heading)"),
    ]
    return rows


def _write_tracks(args: argparse.Namespace, run) -> list[Path]:
    """``--trajectory`` (every pose) and ``--leader-path`` (1 s samples) CSV files."""
    written = []
    if args.trajectory is not None:
        args.trajectory.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(args.trajectory, np.column_stack([run.times, run.poses[:, :2]]),
                   delimiter=",", header="t,x,y", comments="", fmt="%.3f")
        written.append(args.trajectory)
    if args.leader_path is not None:
        args.leader_path.parent.mkdir(parents=True, exist_ok=True)
        t_run = run.times - run.times[0]
        t_path = np.arange(0.0, t_run[-1], 1.0)
        xy = np.column_stack([np.interp(t_path, t_run, run.poses[:, k]) for k in (0, 1)])
        np.savetxt(args.leader_path, np.column_stack([t_path, xy]), delimiter=",",
                   header="t,x,y", comments="", fmt="%.3f")
        written.append(args.leader_path)
    return written


def run(args: argparse.Namespace) -> int:
    if args.sensitivity and args.duration is not None:
        raise UsageError("argument --sensitivity: the sensitivity table is about the whole run; "
                         "drop --duration")
    data = load_data(args.data)
    if args.duration is not None:
        data = first_seconds(data, args.duration)
    figure = args.figure or args.out / FIGURE
    report = args.report or args.out / REPORT
    progress = not args.no_progress
    heading, heading_time, config, dr, run = _run_stages(data, progress)
    score = score_against_gps(run, data)
    minutes = (run.times[-1] - run.times[0]) / 60.0
    whole = run.times[-1] > LOOP_T                   # the run reaches the final loop
    rows = _summary_rows(data, run, dr, score, heading, heading_time)
    width = max(len(k) for k, _ in rows)
    print("Victoria Park EKF-SLAM" + ("" if whole else f" (first {minutes:.1f} min of the run)"))
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    print(f"  reference: {REFERENCE}")
    written = _write_tracks(args, run)
    if not args.no_figure:
        _figure(figure, run, dr, data, score)
        written.append(figure)
    if not args.no_report:
        sens = _sensitivity(data, config, progress) if args.sensitivity else None
        command = args._parser.prog + (f" --duration {args.duration:g}" if not whole else "")
        _write_report(report, rows, config, run, score, sens,
                      os.path.relpath(figure, report.parent), command, whole)
        written.append(report)
    if written:
        print_written(written)
    return 0


def _write_report(
    path: Path, rows, config: VictoriaParkConfig, run: VictoriaParkRun, score: GpsScore, sens: list[str] | None, figure: str,
    command: str, whole: bool,
) -> None:
    """The markdown report; ``whole``: the run reaches the final loop (the comparison with the
    reference and the remarks on particular GPS fixes are about the whole run)."""
    g = config.gates
    header = "| setting | RMS [m] | max [m] | RMS ≤ 1375 s | RMS > 1375 s | aligned RMS | trees | wall [s] |\n|---|---|---|---|---|---|---|---|"
    minutes = (run.times[-1] - run.times[0]) / 60.0
    scope = "" if whole else f" (first {minutes:.1f} min of the run)"
    text = f"""# Victoria Park EKF-SLAM benchmark{scope}

Generated by `{command}{' --sensitivity' if sens else ''}` (2-core CPU machine).
Estimate: the laser point of the truck (where the GPS antenna sits), started at the first GPS fix.
Inputs: encoder speed and steering (40 Hz), the ACFR tree detections of `derived/VictoriaParkSinSincronizar.mat`,
and the vehicle constants L = 2.83 m, H = 0.76 m, a = 3.78 m, b = 0.50 m. GPS scores the result; it is
also used once, over the first 30 m of travel, to orient the start (below). Compared with the
{REFERENCE}, and dead reckoning (≈ 150 m RMS).

## Result

| quantity | value |
|---|---|
""" + "\n".join(f"| {k} | {v} |" for k, v in rows) + f"""

![map]({figure})

## Settings and why

| parameter | value | why |
|---|---|---|
| σ_V (encoder speed) | {config.sigma_speed} m/s | wheel slip and speed quantisation; RMS 1.9–2.2 m anywhere in 0.25–1 m/s (table) |
| σ_α (steering) | {math.degrees(config.sigma_steer):.1f}° | steering sensor plus the kinematic model's missing tyre slip angle |
| model noise Q_f (forward, left, heading) | {config.model_noise[0]} m, {config.model_noise[1]} m, {math.degrees(config.model_noise[2]):.2f}° per √s | additive error of the kinematic model (SPEC §5.1 Q_f), in the vehicle frame: lateral slip and heading drift that no input noise can express |
| σ_ρ (range) | {config.sigma_range} m | a trunk centre from a 0.1–1.5 m wide trunk: the extractor's centre error is a fraction of the diameter |
| σ_β (bearing) | {math.degrees(config.sigma_bearing):.1f}° | 0.5° beam spacing, trunk width at short range, scan timing |
| range window | {config.min_range} m – {config.max_range} m | readings closer than 1 m are not trunks; no upper cut (the scanner reports ≤ 80 m): far trees constrain the heading best, and a 40 m cut costs 0.2 m RMS |
| minimum trunk diameter | {config.min_diameter} m | all detections used |
| gates (χ²₂) | accept {g.accept_gate}, new {g.new_gate} | SPEC §5.4 (0.99 / 0.999), ambiguous between them discarded |
| tentative landmarks | deleted if seen < {g.min_hits} times in their first {g.probation_scans} visits | SPEC §5.4 step 6: drops one-off detections (bushes, people, split trunks); accuracy is the same without it, but the map is 45 % larger and the run slower |
| initial heading | aligned | the map's orientation is unobservable; a 1° error costs ≈ 2.6 m RMS here. The heading is the rotation that aligns the dead-reckoned first 30 m of travel with the GPS track about the first fix (36.3°–36.7° for 20–40 m; the common literature value is 36°) |

GPS handling: the estimate exists at every odometry sample and is linearly interpolated at each GPS
time, so GPS gaps{' (81 longer than 1 s, the longest 58 s)' if whole else ''} only remove comparisons. A fix is a spike,
and is left out, if it is farther than 7 m/s·Δt + 1 m from both its predecessor and its successor
(the truck never exceeds 6.63 m/s; 1 m covers the receiver's jitter). This rule removes {score.n_spikes}
fixes. The error is measured in the GPS frame with no alignment; the aligned RMS is given only to
separate the map's shape from its orientation."""
    if whole:
        text += f""" The largest error comes from a lone fix between
two GPS outages that lies 11.6 m behind its predecessor, against the direction of travel; the rule
keeps it, because its neighbours are far apart in time.

Against the reference: {score.rms:.2f} m vs 3.24 m RMS overall, {score.rms_between(start=LOOP_T):.2f} m vs 8–10 m
after t = 1375 s (the final loop closes: the error returns to its earlier level instead of
drifting), and {run.wall_time:.0f} s vs 409 s of wall time. Wall times are for one BLAS thread
(the script's default) and vary by ±50 % with other load on the 2-core machine.
"""
    else:
        text += """

Only the start of the run was processed (`--duration`); the comparison with the reference is
about the whole run.
"""
    if sens:
        text += f"""
## Sensitivity (one parameter changed at a time)

{header}
{_score_line("default (above)", run, score)}
""" + "\n".join(sens) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


JOB = Job(
    name="slam",
    summary="EKF-SLAM on the real Victoria Park data, scored by GPS",
    description="Victoria Park benchmark: the leader's EKF-SLAM over the whole 26-minute run "
                "of the ACFR truck (odometry and tree detections), scored against GPS.\n\n"
                "Writes a markdown report and a map figure. The data set is not shipped: "
                f"it is read from victoria_park/ in ${DATA_DIR_ENV}, ../shared/data or the user "
                "cache (fleet-env data fetch victoria_park), or from --data DIR.",
    examples=["{prog}                       # whole run: ~30 s, report + map figure",
              "{prog} --duration 120        # the first two minutes",
              "{prog} --trajectory traj.csv --sensitivity"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.evaluation.reports.victoria_park_report"))
