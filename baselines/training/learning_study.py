"""The learning study behind ``benchmarks/results/learning``: PPO (one policy shared by the followers), three
training seeds per plant (known and unknown dynamics), n = 3, evaluated on the thesis
scenario S2 against the thesis controllers C1, C1-FF, C2 and C2-PD on the same 20 seeds.

Steps (each reuses the installed ``baselines`` jobs):

1. ``baselines.training.stable_baselines.train`` with the default :class:`~baselines.training.stable_baselines.TrainConfig`
   for each plant and training seed, into ``--runs`` (TensorBoard logs, checkpoints: not
   committed);
2. copy each run's best policy bundle (by the evaluation callback on whole thesis episodes,
   seeds 10 000+), its ``summary.json``, evaluation log and learning curve into ``--out``;
3. ``baselines.evaluate`` of the ten policies on both plants (S2 as it is: 30 s hold, the
   leader's EKF-SLAM estimate), paired to C1, into ``--out`` (``evaluation.md``/``.csv``,
   comparison figures);
4. ``learning_curves.png``: the evaluation return per follower while training (every seed),
   against the thesis controllers' mean return per follower on the same scenario.

Usage (``benchmarks/learning_results.py`` is the same with ``--out`` defaulting to
``benchmarks/results/learning``)::

    python -m baselines.training.learning_study --out DIR                  # train 6 runs, evaluate
    python -m baselines.training.learning_study --out DIR --skip-training  # evaluate DIR's bundles
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from baselines.evaluation.harness import FIRST_SEED, REFERENCE_LABELS, Evaluation, evaluate
from baselines.training.stable_baselines import TrainConfig, read_evaluations, train
from fleet_env.render.plots import label_colors, save_figure

DYNAMICS = ("known", "unknown")
SEEDS = (0, 1, 2)


def run_name(dynamics: str, seed: int) -> str:
    return f"ppo_{dynamics}_s{seed}"


def collect_run(run: Path, target: Path) -> None:
    """Copy what is committed of a training run folder: the evaluation callback's best bundle
    (validation seeds 10 000+ on whole thesis episodes; the table's seeds are 100 000+), else
    the final one, with the run's ``summary.json``, evaluation log and learning curve."""
    if target.exists():
        shutil.rmtree(target)
    best = run / "best"
    shutil.copytree(best if best.is_dir() else run / "final", target)
    for name in ("summary.json", "learning_curve.png"):
        shutil.copy2(run / name, target / name)
    shutil.copytree(run / "eval", target / "eval")


def train_runs(runs: Path, out: Path, timesteps: int | None = None) -> None:
    """Train PPO per plant and seed into ``runs/ppo_<plant>_s<seed>``, collect into ``out``."""
    for dynamics in DYNAMICS:
        for seed in SEEDS:
            config = TrainConfig(dynamics=dynamics, seed=seed,
                                 **({"total_timesteps": timesteps} if timesteps else {}))
            result = train(config, runs / run_name(dynamics, seed))
            collect_run(result.out, out / run_name(dynamics, seed))
            print(f"{dynamics}, seed {seed}: {result.timesteps} timesteps in "
                  f"{result.wall_time:.0f} s")


def evaluate_bundles(out: Path, seeds: int) -> Evaluation:
    """The ten policies on both plants, paired to C1; writes the tables and figures."""
    policies: dict[str, Path | str] = {REFERENCE_LABELS[name]: name for name in REFERENCE_LABELS}
    for dynamics in DYNAMICS:
        for seed in SEEDS:
            policies[f"PPO {dynamics}-trained s{seed}"] = out / run_name(dynamics, seed)
    result = evaluate(policies, scenarios="thesis_s2", dynamics=DYNAMICS, n_followers=3,
                      seeds=range(FIRST_SEED, FIRST_SEED + seeds), reference="C1")
    result.write(out)
    return result


def plot_curves(out: Path, evaluation: Evaluation):
    """Per plant: PPO's evaluation return per follower while training, and the reference
    controllers' mean return per follower on the evaluation scenario (dashed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.0), layout="constrained")
    axes = fig.subplots(1, len(DYNAMICS), squeeze=False)[0]
    for ax, case in zip(axes, evaluation.cases):
        for seed in SEEDS:
            steps, returns = read_evaluations(out / run_name(case.dynamics, seed))
            if len(steps):
                ax.plot(steps, returns.mean(axis=1), "o-", ms=2.5, lw=1.0,
                        color=f"C{4 + seed}", label=f"PPO seed {seed}")
        colors = label_colors(list(REFERENCE_LABELS.values()))
        for label in REFERENCE_LABELS.values():
            value = evaluation.result(case, label).summary["return"].mean / case.n_followers
            ax.axhline(value, color=colors[label], ls="--", lw=1.2, label=label)
        ax.set_yscale("symlog", linthresh=100.0)
        ax.set_ylim(-1e7, -50.0)   # every return is negative; runaway evaluations go off
        ax.set_xlabel("training timesteps (follower steps)")
        ax.set_ylabel("return per follower, thesis S2")
        ax.set_title(f"PPO trained and evaluated on {case.dynamics} dynamics", fontsize="small")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle("PPO, one policy shared by 3 followers: evaluation return while training "
                 "(2 whole S2 episodes per point; below -1e7 off the plot)")
    return save_figure(fig, out / "learning_curves.png", dpi=90)


def run_study(out: str | Path, runs: str | Path = "runs/learning", *, train_first: bool = True,
              timesteps: int | None = None, seeds: int = 20) -> Evaluation:
    """The whole study: train (unless ``train_first`` is False), evaluate, plot."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if train_first:
        train_runs(Path(runs), out, timesteps)
    evaluation = evaluate_bundles(out, seeds)
    plot_curves(out, evaluation)
    return evaluation


def main(argv: Sequence[str] | None = None, *, prog: str | None = None,
         default_out: str | None = None) -> int:
    parser = argparse.ArgumentParser(prog=prog or "python -m baselines.training.learning_study",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=default_out, required=default_out is None,
                        help="results folder" + (f" (default {default_out})"
                                                 if default_out else ""))
    parser.add_argument("--runs", default="runs/learning", help="training output folder")
    parser.add_argument("--skip-training", action="store_true",
                        help="evaluate the bundles already in --out")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="training timesteps per plant (default: TrainConfig's)")
    parser.add_argument("--seeds", type=int, default=20, help="evaluation seeds")
    args = parser.parse_args(argv)
    evaluation = run_study(args.out, args.runs, train_first=not args.skip_training,
                           timesteps=args.timesteps, seeds=args.seeds)
    print(evaluation.markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
