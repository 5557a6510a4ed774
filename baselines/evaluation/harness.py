"""Paired evaluation of policies on fixed seeds and scenarios, with tables and figures.

``baselines.evaluate(policies, scenarios=..., dynamics=..., seeds=...)`` runs every policy on
every case (scenario x plant x fleet size, or declared :class:`Case` s with their own config
overrides, optionally on a named task of :data:`fleet_env.presets.TASKS`) with the *same*
seeds, one batched :func:`~baselines.evaluation.rollout.rollout`
per cell (:func:`run_cell`, which also turns a diverging controller into a failed cell),
reduces each episode to :func:`~baselines.evaluation.metrics.episode_values` (SPEC §7.3 plus
the return and collision count) and summarises them over the seeds (mean and Student-t
95 % interval). Because the seeds are shared, policies are also compared *paired*: the
per-seed difference to a reference policy, with its own interval, removes the seed-to-seed
spread that both share. Tables and CSV go through :mod:`baselines.evaluation.catalog`; the
thesis reproduction is ``evaluate`` over its declared studies.

Evaluation never sees a training realisation by default: ``evaluate()`` runs seeds
``FIRST_SEED, FIRST_SEED + 1, ...`` (training uses seeds below 20,000) and replaces the
training pool of leader SLAM realisations (``slam.seed = 0``, the default of every training
config, pool realisation ``k`` seeded by ``(slam.seed, k)``) by the evaluation pool
:data:`EVALUATION_SLAM_SEED`. The pool is kept (``pool_size=16``) rather than a fresh SLAM
run per episode, which costs ~0.2-0.4 s per episode and SLAM realisation. A config or
override with another ``slam.seed`` is used as it is; ``slam_seed=None`` keeps the config's
pool (e.g. to evaluate on the training realisations on purpose).

``Evaluation.write(out)`` writes ``evaluation.md``, ``evaluation.csv`` and one comparison
figure per case (:func:`fleet_env.render.plots.plot_comparison`). ``python -m
baselines.evaluation.harness --policy pf_fbl --policy ppo=path/to/bundle ...`` does it all
from the command line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluation.catalog import (
    FLEET_KEYS,
    format_cell,
    headers,
    markdown_table,
    metric_cells,
    write_metrics_csv,
)
from baselines.evaluation.metrics import Interval, episode_values, summarize
from baselines.evaluation.rollout import rollout
from baselines.jobs import Job, UsageError, print_written, usage_errors
from baselines.policies.learned import load_model, load_policy
from baselines.policies.protocol import Policy, check_policy, looks_like_policy
from baselines.policies.registry import LABELS, POLICIES, make_policy
from fleet_env.config import DYNAMICS, SCENARIOS, FleetConfig, SlamSettings, make_config
from fleet_env.presets import TASKS, task_overrides
from fleet_env.recording import EpisodeRecord

#: A policy to evaluate: a reference-policy name, a policy-bundle folder, a factory
#: ``config -> Policy`` or a ready :class:`~baselines.policies.protocol.Policy`.
PolicySource = str | Path | Callable[[FleetConfig], Policy] | Policy

REFERENCE_LABELS = LABELS   # the thesis names of the reference policies (C1, C1-FF, C2, C2-PD)

#: The markdown table's metrics (:data:`~baselines.evaluation.catalog.CATALOG` keys); the CSV
#: has all metrics.
COLUMNS = ("return", "radius_rms_moving", "spacing_rms_moving", "shape_rms_hold",
           "shape_rms_moving", "shape_rms_tail", "settling_time", "min_distance_ff",
           "collision_steps", "effort", "peak_torque", "saturation")
#: Metrics compared paired against the reference in the markdown table.
PAIRED = ("return", "shape_rms_moving")
#: The fleet-management metrics the markdown table adds for a case whose cells have them.
FLEET_COLUMNS = ("formation_rms_moving", "reconfiguration_time", "reconfiguration_time_switch",
                 "reconfiguration_time_failure", "reconfiguration_time_arrival",
                 "reconfiguration_collisions", "broadcast_age_mean")
#: First evaluation seed of the command line: training uses seeds below 20_000 (fleets
#: ``seed + 1000 * stage + b``, evaluation callback ``seed + 10_000 + b``).
FIRST_SEED = 100_000
#: SLAM pool seed of the training episodes (every training config keeps the default).
TRAINING_SLAM_SEED = SlamSettings().seed
#: SLAM pool seed of the evaluation episodes (``slam.seed``), disjoint from training's (0).
EVALUATION_SLAM_SEED = FIRST_SEED
#: Episodes of a default evaluation.
DEFAULT_SEEDS = tuple(range(FIRST_SEED, FIRST_SEED + 10))


@dataclass(frozen=True)
class Case:
    """One environment configuration every policy runs on; ``overrides`` are further
    :class:`~fleet_env.config.FleetConfig` fields of this case (e.g. the localization);
    ``task`` a named task whose overrides apply first (:func:`fleet_env.make_config`)."""

    scenario: str
    dynamics: str
    n_followers: int
    overrides: tuple[tuple[str, Any], ...] = ()
    task: str | None = None

    @property
    def label(self) -> str:
        extra = "".join(f", {k}={v}" for k, v in self.overrides)
        task = f"{self.task}: " if self.task else ""
        return f"{task}{self.scenario}, n = {self.n_followers}, {self.dynamics}{extra}"

    @property
    def slug(self) -> str:
        extra = "".join(f"_{v}" for _, v in self.overrides)
        task = f"{self.task}_" if self.task else ""
        return f"{task}{self.scenario}_n{self.n_followers}_{self.dynamics}{extra}"

    def config(self, config: FleetConfig | None = None, **overrides: Any) -> FleetConfig:
        """The case's env configuration over ``config`` and the common ``overrides``."""
        return make_config(config, task=self.task, scenario=self.scenario,
                           dynamics=self.dynamics, n_followers=self.n_followers,
                           **overrides, **dict(self.overrides))


@dataclass
class Result:
    """One (case, policy) cell: per-seed metric values (B,), their summaries, the record
    (its first episodes, or None) and the policy's bandwidth ratio lambda_in/omega_o when it
    has one (C2, SPEC §6.4)."""

    case: Case
    policy: str
    values: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict[str, Interval] = field(default_factory=dict)
    wall_time: float = 0.0
    failure: str = ""
    record: EpisodeRecord | None = None
    bandwidth_ratio: float = float("nan")


def paired_difference(a: np.ndarray, b: np.ndarray, confidence: float = 0.95) -> Interval:
    """Mean and t-interval of ``a - b`` over the seeds where both are finite (paired)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired values need the same seeds, got shapes {a.shape} and "
                         f"{b.shape}")
    both = np.isfinite(a) & np.isfinite(b)
    return summarize(np.where(both, a, 0.0) - np.where(both, b, np.nan), confidence)


def run_cell(case: Case, label: str, policy: Policy, config: FleetConfig, seeds: list[int],
             keep: int | None = None) -> Result:
    """One batched rollout of ``policy`` over ``seeds``, reduced to per-seed values and
    intervals; ``keep`` episodes of the record are kept (None: all). A controller that
    diverges (a non-finite action) is a failed cell, not an error."""
    ratio = float(getattr(policy, "bandwidth_ratio", float("nan")))
    try:
        record = rollout(config, policy, seeds)
    except FloatingPointError as error:   # a diverging controller is a result, too
        return Result(case, label, failure=f"diverged ({error})", bandwidth_ratio=ratio)
    values = episode_values(record)
    kept = None if keep == 0 else record if keep is None else record.select(
        slice(0, min(keep, record.num_envs)))
    return Result(case, label, values=values, summary={k: summarize(v) for k, v in values.items()},
                  wall_time=record.wall_time, record=kept, bandwidth_ratio=ratio)


@dataclass
class Evaluation:
    """All cells of an evaluation; ``reference`` is the policy the paired columns compare to."""

    cases: list[Case]
    policies: list[str]
    seeds: list[int]
    results: dict[tuple[Case, str], Result]
    reference: str

    def result(self, case: Case, policy: str) -> Result:
        return self.results[(case, policy)]

    def paired(self, case: Case, policy: str, metric: str) -> Interval | None:
        """``policy - reference`` of ``metric`` on ``case``, paired over the seeds."""
        this, ref = self.result(case, policy), self.result(case, self.reference)
        if this.failure or ref.failure or metric not in this.values or metric not in ref.values:
            return None
        return paired_difference(this.values[metric], ref.values[metric])

    # ------------------------------------------------------------------ output
    def columns(self, case: Case) -> tuple[str, ...]:
        """:data:`COLUMNS`, and the :data:`FLEET_COLUMNS` some cell of ``case`` has."""
        present = {k for p in self.policies for k in self.result(case, p).summary}
        return COLUMNS + tuple(k for k in FLEET_COLUMNS if k in present)

    def table(self, case: Case, keys: Sequence[str] | None = None,
              paired: Sequence[str] = PAIRED) -> str:
        """The markdown table of one case: a row per policy, ``keys`` (default
        :meth:`columns`) and Δ ``paired``."""
        keys = self.columns(case) if keys is None else keys
        rows = []
        for policy in self.policies:
            cell = self.result(case, policy)
            deltas = [("–" if policy == self.reference or cell.failure
                       else format_cell(key, self.paired(case, policy, key))) for key in paired]
            rows.append([policy] + metric_cells(cell.summary, keys, cell.failure) + deltas)
        return markdown_table(["policy"] + headers(keys) + ["Δ " + h for h in headers(paired)],
                              rows)

    def markdown(self) -> str:
        """The comparison table, one section per case."""
        lines = [f"Mean ± half-width of the 95 % Student-t interval over {len(self.seeds)} "
                 f"seeds ({_seed_text(self.seeds)}), the same seeds and env configuration "
                 f"for every policy; Δ columns: paired difference to {self.reference} "
                 f"(per-seed difference, its own 95 % interval). A count (k/{len(self.seeds)})"
                 f" means only k episodes had a finite value (t_s: settled in the hold). "
                 f"Return: sum of all followers' rewards over the episode.", ""]
        if any(k in FLEET_KEYS for case in self.cases for k in self.columns(case)):
            lines[0] += (" Fleet tasks: E_f is the formation error over the live followers, "
                         "t_r the time from a fleet event until it stays below 0.05 L "
                         "(count k/B: settled before the next event or the end).")
        for case in self.cases:
            lines += [f"## {case.label}", "", self.table(case)]
        return "\n".join(lines)

    def write_csv(self, path: str | Path) -> Path:
        """Every metric of every cell: mean, 95 % half-width, finite count, and the paired
        difference to the reference (mean, half-width)."""
        labels, summaries, paired = [], [], []
        for case in self.cases:
            for policy in self.policies:
                cell = self.result(case, policy)
                labels.append({"task": case.task or "", "scenario": case.scenario,
                               "dynamics": case.dynamics,
                               "n_followers": case.n_followers, "policy": policy,
                               "seeds": len(self.seeds), "failure": cell.failure})
                summaries.append(cell.summary)
                paired.append({} if policy == self.reference else
                              {k: self.paired(case, policy, k) for k in cell.summary})
        return write_metrics_csv(path, labels, summaries, paired)

    def figures(self, out: str | Path, metric: str | None = None, episodes: int = 5
                ) -> list[Path]:
        """Per case, :func:`~fleet_env.render.plots.plot_comparison` of ``metric`` over time
        and J_tau, over the first ``episodes`` seeds of every policy that ran (default
        metric: ``formation_error`` for fleet-managed records, else ``shape_error``)."""
        from fleet_env.render.plots import plot_comparison, save_figure

        written = []
        for case in self.cases:
            groups = {}
            for policy in self.policies:
                record = self.result(case, policy).record
                if record is not None:
                    groups[policy] = record.select(slice(0, episodes))
            if not groups:
                continue
            fleet = any(r.fleet_managed for r in groups.values())
            key = metric or ("formation_error" if fleet else "shape_error")
            fig = plot_comparison(groups, metric=key)
            fig.axes[0].set_yscale("log")
            fig.suptitle(f"{case.label}: {key.replace('_', ' ')} and control cost")
            written.append(save_figure(fig, Path(out) / f"comparison_{case.slug}.png", dpi=90))
        return written

    def write(self, out: str | Path, figures: bool = True) -> list[Path]:
        """``evaluation.md``, ``evaluation.csv`` and (``figures``) the comparison PNGs."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        md = out / "evaluation.md"
        md.write_text("# Policy evaluation\n\n" + self.markdown())
        written = [md, self.write_csv(out / "evaluation.csv")]
        if figures:
            written += self.figures(out)
        return written


def _seed_text(seeds: Sequence[int]) -> str:
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(str(s) for s in seeds)


# ---------------------------------------------------------------------- running
def _resolve(source: PolicySource, config: FleetConfig, label: str) -> Policy:
    """A policy for ``config`` from any :data:`PolicySource`."""
    if isinstance(source, str) and source in POLICIES:
        return make_policy(source, config)
    if isinstance(source, (str, Path)):
        if Path(source).is_file() and Path(source).suffix == ".zip":
            try:                      # a plain SB3 model, saved outside a bundle
                return load_model(source, config, name=label)
            except ValueError as error:
                raise ValueError(f"policy {label!r}: {error}") from error
        if not Path(source).is_dir():
            raise ValueError(f"policy {label!r}: {str(source)!r} is neither a reference policy "
                             f"{list(POLICIES)}, a policy-bundle folder nor an SB3 model .zip")
        return load_policy(source, config, name=label)
    if looks_like_policy(source):
        return check_policy(source, f"policy {label!r}")
    if callable(source):
        return check_policy(source(config), f"policy {label!r} (made by its factory)")
    raise TypeError(f"policy {label!r}: expected a policy name, a bundle folder, a factory or "
                    f"a Policy, got {type(source).__name__}")


def _labelled(policies: Mapping[str, PolicySource] | Sequence[str]) -> dict[str, PolicySource]:
    if isinstance(policies, Mapping):
        named = dict(policies)
    elif isinstance(policies, (list, tuple)):
        named = {REFERENCE_LABELS.get(p, str(p)): p for p in policies}
        if len(named) != len(policies):
            raise ValueError(f"policies {list(policies)} give duplicate labels; pass a dict")
    else:
        raise TypeError(f"policies must be a dict {{label: policy}} or a list of names, got "
                        f"{type(policies).__name__}")
    if not named:
        raise ValueError("evaluate() needs at least one policy")
    return named


def _choices(values: str | Sequence[str], allowed: Sequence[str], name: str) -> list[str]:
    values = [values] if isinstance(values, str) else list(values)
    bad = [v for v in values if v not in allowed]
    if not values or bad:
        raise ValueError(f"{name} must be a non-empty list from {list(allowed)}, got {values}")
    return values


def product_cases(scenarios: str | Sequence[str] | None, dynamics: str | Sequence[str],
                  n_followers: int | Sequence[int] | None, task: str | None = None
                  ) -> list[Case]:
    """Every (scenario, plant, fleet size) combination, validated, on ``task`` (a name of
    :data:`~fleet_env.presets.TASKS` or None); a None scenario or fleet size is the task's
    (else ``thesis_s2`` and 3)."""
    preset = task_overrides(task)
    scenarios = preset.get("scenario", "thesis_s2") if scenarios is None else scenarios
    n_followers = preset.get("n_followers", 3) if n_followers is None else n_followers
    sizes = [n_followers] if isinstance(n_followers, int) else list(n_followers)
    return [Case(s, d, n, task=task) for s in _choices(scenarios, SCENARIOS, "scenarios")
            for d in _choices(dynamics, DYNAMICS, "dynamics") for n in sizes]


def evaluate(policies: Mapping[str, PolicySource] | Sequence[str], *,
             scenarios: str | Sequence[str] | None = None,
             dynamics: str | Sequence[str] = ("known", "unknown"),
             n_followers: int | Sequence[int] | None = None, task: str | None = None,
             seeds: Sequence[int] = DEFAULT_SEEDS,
             reference: str | None = None, config: FleetConfig | None = None,
             keep_records: int | None = 5, cases: Sequence[Case] | None = None,
             progress: Callable[[Case, str], None] | None = None,
             slam_seed: int | None = EVALUATION_SLAM_SEED, **overrides: Any) -> Evaluation:
    """Evaluate ``policies`` on every case, paired over ``seeds``.

    Parameters
    ----------
    policies : ``{label: source}`` or a list of reference-policy names (labelled C1, C1-FF,
        C2, C2-PD). A source is a name of :data:`baselines.POLICIES`, a policy-bundle folder
        (:mod:`baselines.policies.learned`), a factory ``config -> Policy`` (called once per
        case), or a ready :class:`~baselines.policies.protocol.Policy` (used as it is).
    scenarios, dynamics, n_followers : the cases (their product), unless ``cases`` lists
        them explicitly (each with its own config overrides and task). Scenarios default
        to the task's or ``thesis_s2``, fleet sizes to the task's or 3.
    task : a named task of :data:`fleet_env.presets.TASKS` every product case runs
        (``ValueError`` naming the tasks for another name); its overrides apply first.
    seeds : episode seeds, the same for every policy (env ``b`` of a rollout is the
        ParallelEnv reset with ``seeds[b]``, the policy reset with it too). Default
        :data:`DEFAULT_SEEDS` (``FIRST_SEED`` ... ``FIRST_SEED + 9``, none a training seed).
    reference : the label the paired differences compare to (default: the first).
    config, overrides : the common env configuration (``FleetConfig`` fields).
    keep_records : episodes of each cell's record kept for figures (None: all, 0: none).
    progress : called with (case, label) before each cell runs.
    slam_seed : ``slam.seed`` of every case whose config keeps the training default (0)
        (default :data:`EVALUATION_SLAM_SEED`: no leader SLAM realisation of training is
        seen); None keeps the config's.

    Notes
    -----
    A policy that produces a non-finite action (e.g. a diverging adaptive law) is recorded
    as a failed cell instead of aborting the evaluation.
    """
    named = _labelled(policies)
    reference = next(iter(named)) if reference is None else reference
    if reference not in named:
        raise ValueError(f"reference {reference!r} is not one of the policies {list(named)}")
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be a non-empty list of distinct ints, got {seeds}")
    cases = (product_cases(scenarios, dynamics, n_followers, task) if cases is None
             else list(cases))
    results: dict[tuple[Case, str], Result] = {}
    for case in cases:
        cfg = case.config(config, **overrides)
        if slam_seed is not None and cfg.slam.seed == TRAINING_SLAM_SEED:
            cfg = make_config(cfg, slam=replace(cfg.slam, seed=slam_seed))
        for label, source in named.items():
            if progress is not None:
                progress(case, label)
            results[(case, label)] = run_cell(case, label, _resolve(source, cfg, label), cfg,
                                              seeds, keep_records)
    return Evaluation(cases, list(named), seeds, results, reference)


# ---------------------------------------------------------------------- command line
def _policy_argument(text: str) -> tuple[str, str]:
    label, sep, source = text.partition("=")
    if not sep:
        return REFERENCE_LABELS.get(text, text), text
    if not label or not source:
        raise argparse.ArgumentTypeError(f"expected NAME or LABEL=SOURCE, got {text!r}")
    return label, source


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``fleet-env evaluate``."""
    parser.add_argument("--policy", action="append", type=_policy_argument, default=None,
                        metavar="NAME|LABEL=SOURCE",
                        help=f"a reference policy {list(POLICIES)} or LABEL=BUNDLE_FOLDER "
                             f"(repeatable; default: all reference policies)")
    parser.add_argument("--task", choices=sorted(TASKS), default=None,
                        help="a named fleet task (fleet_env.presets.TASKS); its scenario and "
                             "fleet size are the defaults")
    parser.add_argument("--scenario", action="append", choices=SCENARIOS, default=None,
                        help="scenario (repeatable; default the task's, else thesis_s2)")
    parser.add_argument("--dynamics", action="append", choices=DYNAMICS, default=None,
                        help="plant (repeatable; default known and unknown)")
    parser.add_argument("--n-followers", type=int, action="append", default=None,
                        help="fleet size (repeatable; default the task's, else 3)")
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    parser.add_argument("--first-seed", type=int, default=FIRST_SEED,
                        help=f"first seed (default {FIRST_SEED}, away from the seeds "
                             f"baselines.training uses)")
    parser.add_argument("--reference", default=None, help="label of the paired reference")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-figures", action="store_true", help="tables only")


def run(args: argparse.Namespace) -> int:
    """Evaluate the policies of the parsed arguments and write the tables and figures."""
    pairs = args.policy or [(REFERENCE_LABELS[p], p) for p in POLICIES]
    labels = [label for label, _ in pairs]
    if len(set(labels)) != len(labels):
        raise UsageError(f"argument --policy: duplicate policy labels {labels}")
    with usage_errors():
        result = evaluate(dict(pairs), scenarios=args.scenario, task=args.task,
                          dynamics=args.dynamics or list(DYNAMICS),
                          n_followers=args.n_followers,
                          seeds=range(args.first_seed, args.first_seed + args.seeds),
                          reference=args.reference, keep_records=0 if args.no_figures else 5)
    written = result.write(args.out, figures=not args.no_figures)
    print(result.markdown())
    print_written(written)
    return 0


JOB = Job(
    name="evaluate",
    summary="compare policies paired over fixed seeds: tables, figures",
    description="Evaluate policies paired over fixed seeds and scenarios: every policy runs "
                "on the same seeds, so the paired differences to the reference policy have "
                "tight intervals. Writes evaluation.md/.csv and comparison figures.",
    examples=["{prog} --policy pf_fbl --policy nn_adaptive --seeds 5 --out out/eval",
              "{prog} --policy ppo=out/ppo/best --policy nn_adaptive --out out/eval",
              "{prog} --task follower_failure --dynamics known --seeds 5 --out out/failure"],
    add_arguments=add_arguments, run=run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m baselines.evaluation.harness``: the ``evaluate`` job on its own."""
    return JOB.main(argv, prog="python -m baselines.evaluation.harness")


if __name__ == "__main__":
    sys.exit(main())
