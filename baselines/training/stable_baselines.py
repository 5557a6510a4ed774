"""Train Stable-Baselines3 policies on the fleet task: PPO with one policy shared by every
follower, SAC on the centralized Gymnasium id.

``train(TrainConfig(...), out)`` (or ``python -m baselines.training.stable_baselines --out DIR``) builds the
environments, trains with a progress bar, TensorBoard logs (``out/tb``), periodic
checkpoints (``out/checkpoints``, with the ``VecNormalize`` statistics) and an evaluation
callback on the *real* thesis scenario (``out/eval/evaluations.npz``; the best model so far is
a policy bundle in ``out/best``), then writes the final policy bundle (``out/final``, see
:mod:`baselines.policies.learned`), ``out/learning_curve.png`` and ``out/summary.json``. The
untrained and the final policy are evaluated too, so even a run shorter than ``eval_freq``
has a learning curve. SB3 trains in whole rollouts (PPO: ``n_fleets x N x n_steps``
follower steps), so the request is rounded up to them before training
(:attr:`TrainConfig.planned_timesteps`) and the progress bar counts what is trained.

The task setup (the defaults of :class:`TrainConfig`):

* **PPO, shared policy** (``algorithm="ppo"``): ``fleet_env.sb3_vec_env`` makes every follower
  of ``n_fleets`` fleets one SB3 sub-env, so one network acts for all followers from their own
  observations (native parameter sharing, decentralized execution) and learns from all of
  their per-agent rewards.
* **SAC, centralized** (``algorithm="sac"``): ``gym.make("fleet_env/LeaderFollower-v0")``, one
  network for the fleet (concatenated observations, ``2N`` torques, the team reward).
* Both: actions rescaled to [-1, 1] (the model's action times the torque limit is the torque),
  observations and rewards normalised by ``VecNormalize`` (rewards only while training: the
  runaway potential of a robot that drove off is quadratic in distance).
* Training episodes: thesis S1 and S2 side by side (half of the fleets each, in every
  rollout: S1 turns left early, S2 runs straight and then turns right; a policy that has only
  seen the leader go straight loses it in the first turn), with a 3 s hold (instead of 30 s)
  and a 10 s tail (instead of 20 s), so that even the short episodes of the curriculum's
  first stages have the leader move (a policy trained on standing-leader episodes holds the
  formation but lags behind a moving leader); evaluation (the callback, and
  :func:`baselines.evaluate`) runs the unchanged thesis scenario S2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from baselines.jobs import (
    Job,
    UsageError,
    add_config_overrides,
    print_written,
    progress_bar,
    usage_errors,
)
from baselines.policies.features import FRAMES, FeatureMap
from baselines.policies.learned import ALGORITHMS, BundleInfo, env_settings, save_bundle
from baselines.policies.protocol import EnvSpec
from fleet_env.actions import action_bounds
from fleet_env.config import (
    ACTION_MODES,
    DYNAMICS,
    NESTED_KEYWORDS,
    SCENARIOS,
    FleetConfig,
    make_config,
)
from fleet_env.presets import TASKS, task_overrides
from fleet_env.validation import (check_choice, check_count, check_counts, check_flag,
                                  check_instance, check_positive, check_probability)

#: FleetConfig overrides of the training episodes (see the module docstring).
TRAINING_TASK: tuple[tuple[str, Any], ...] = (("hold_time", 3.0), ("tail_time", 10.0))
#: Leader paths of the training episodes, half of the fleets on each: S1 turns left by 45 deg
#: in its first 40 s, S2 runs straight for 50 s and then turns right.
TRAINING_SCENARIOS: tuple[str, ...] = ("thesis_s1", "thesis_s2")
#: Curriculum stages (fraction of the timesteps, max_cycles of the training episodes).
CURRICULUM: tuple[tuple[float, int | None], ...] = ((0.1, 100), (0.1, 200), (0.15, 400),
                                                    (0.25, 800), (0.4, 1600))
#: ... and of the evaluation episodes: the thesis scenario S2 as it is.
THESIS_TASK: tuple[tuple[str, Any], ...] = (("scenario", "thesis_s2"),)


@dataclass(frozen=True, kw_only=True)
class PPOSettings:
    """PPO hyperparameters (SB3 names). ``n_fleets`` fleets of N followers give
    ``n_fleets * N`` sub-envs; a rollout is ``n_steps`` steps of all of them. ``log_std_init``
    is the initial log standard deviation of the Gaussian over actions in [-1, 1]
    (-2: about 0.7 N m of exploration torque per wheel: the torque limit accelerates a robot
    at up to 20 m/s^2, and larger white-noise torques spin the frictionless robots up before
    the policy has learnt to brake). ``target_kl`` stops an update's epochs early when the
    policy moves too far (SB3: at 1.5 x target_kl); without it, the first whole episodes of the
    curriculum's last stage, whose late states the policy has never seen, produce one update
    of KL ~1.6 that undoes what the short episodes taught."""

    n_fleets: int = 16
    n_steps: int = 256
    batch_size: int = 512
    n_epochs: int = 10
    learning_rate: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    target_kl: float | None = 0.02
    log_std_init: float = -2.0
    net_arch: tuple[int, ...] = (128, 128)

    def __post_init__(self) -> None:
        for name in ("n_fleets", "n_steps", "batch_size", "n_epochs"):
            check_count(f"ppo.{name}", getattr(self, name), 1)
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            check_positive(f"ppo.{name}", getattr(self, name))
        if self.target_kl is not None:
            check_positive("ppo.target_kl", self.target_kl)
        for name in ("gamma", "gae_lambda"):
            check_probability(f"ppo.{name}", getattr(self, name), allow_zero=False)
        check_positive("ppo.ent_coef", self.ent_coef, allow_zero=True)
        check_counts("ppo.net_arch", self.net_arch)

    def model_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO``."""
        return dict(n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                    learning_rate=self.learning_rate, gamma=self.gamma,
                    gae_lambda=self.gae_lambda, clip_range=self.clip_range,
                    ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm,
                    target_kl=self.target_kl, policy_kwargs=dict(log_std_init=self.log_std_init,
                                       net_arch=list(self.net_arch)))


@dataclass(frozen=True, kw_only=True)
class SACSettings:
    """SAC hyperparameters (SB3 names) for the centralized view (one env)."""

    learning_rate: float = 3e-4
    buffer_size: int = 300_000
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 5_000
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: tuple[int, ...] = (256, 256)

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "learning_starts", "train_freq",
                     "gradient_steps"):
            check_count(f"sac.{name}", getattr(self, name), 1)
        check_positive("sac.learning_rate", self.learning_rate)
        for name in ("gamma", "tau"):
            check_probability(f"sac.{name}", getattr(self, name), allow_zero=False)
        check_counts("sac.net_arch", self.net_arch)

    def model_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.SAC``."""
        return dict(learning_rate=self.learning_rate, buffer_size=self.buffer_size,
                    batch_size=self.batch_size, gamma=self.gamma, tau=self.tau,
                    learning_starts=self.learning_starts, train_freq=self.train_freq,
                    gradient_steps=self.gradient_steps,
                    policy_kwargs=dict(net_arch=list(self.net_arch)))


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """A training run.

    Attributes
    ----------
    algorithm : ``"ppo"`` (shared policy over the followers) or ``"sac"`` (centralized).
    n_followers, dynamics : the fleet (``"known"``/``"unknown"`` plant, SPEC §1.4).
    total_timesteps : SB3 timesteps: follower steps for PPO (every follower's step counts),
        fleet steps for SAC.
    seed : seeds SB3 (``set_random_seed``), the training fleets (``seed + b``) and the
        evaluation fleets (``seed + 10_000 + b``).
    train_scenarios : the training fleets are split evenly over these scenarios
        (:data:`TRAINING_SCENARIOS`), all in every rollout.
    train_task, eval_task : ``FleetConfig`` overrides (pairs) of the training and the
        evaluation episodes (:data:`TRAINING_TASK`, :data:`THESIS_TASK`).
    curriculum : stages ``(fraction of total_timesteps, max_cycles)`` of the training
        episodes, run in order (``max_cycles=None``: the whole training episode). The default
        starts with 5 s episodes, where an untrained policy cannot drive the robots far
        away, and doubles them up to 80 s (the leader's first turns): a policy trained only
        on short episodes has never had to follow a turning leader and drives the robots off
        in longer ones. A last stage on whole episodes (the leader's abrupt stop) made PPO
        collapse in every run we tried, even with ``target_kl``; the evaluation callback on
        whole thesis episodes keeps the best policy. The normalisation statistics carry
        over.
    eval_freq : evaluate every this many timesteps (counted as ``total_timesteps``).
    eval_fleets : fleet episodes per evaluation (each a full thesis episode).
    checkpoint_freq : save a checkpoint every this many timesteps.
    progress_bar, tensorboard : SB3's tqdm/rich progress bar; TensorBoard logs in ``out/tb``.
    observation_frame : ``"body"`` (default): the policy sees its observation rotated into
        its body frame (:mod:`baselines.policies.features`), ``"world"``: as the env gives it.
    threads : torch threads while training (restored afterwards); 1 by default, which is
        also the fastest for these small networks on a loaded 2-core machine. None: leave
        torch's setting alone.
    ppo, sac : the algorithms' hyperparameters.
    """

    algorithm: str = "ppo"
    n_followers: int = 3
    dynamics: str = "known"
    total_timesteps: int = 6_000_000
    seed: int = 0
    train_scenarios: tuple[str, ...] = TRAINING_SCENARIOS
    train_task: tuple[tuple[str, Any], ...] = TRAINING_TASK
    eval_task: tuple[tuple[str, Any], ...] = THESIS_TASK
    curriculum: tuple[tuple[float, int | None], ...] = CURRICULUM
    eval_freq: int = 250_000
    eval_fleets: int = 2
    checkpoint_freq: int = 1_000_000
    progress_bar: bool = True
    tensorboard: bool = True
    observation_frame: str = "body"
    threads: int | None = 1
    ppo: PPOSettings = field(default_factory=PPOSettings)
    sac: SACSettings = field(default_factory=SACSettings)

    def __post_init__(self) -> None:
        check_choice("algorithm", self.algorithm, ALGORITHMS)
        check_choice("dynamics", self.dynamics, DYNAMICS)
        for name in ("total_timesteps", "eval_freq", "eval_fleets", "checkpoint_freq"):
            check_count(name, getattr(self, name), 1)
        check_choice("observation_frame", self.observation_frame, FRAMES)
        if self.threads is not None:
            check_count("threads", self.threads, 1)
        check_count("seed", self.seed)
        for name in ("progress_bar", "tensorboard"):
            check_flag(name, getattr(self, name))
        check_instance("ppo", self.ppo, PPOSettings)
        check_instance("sac", self.sac, SACSettings)
        self._check_curriculum()
        if (not isinstance(self.train_scenarios, tuple) or not self.train_scenarios
                or len(set(self.train_scenarios)) != len(self.train_scenarios)):
            raise ValueError(f"invalid field 'train_scenarios': must be a non-empty tuple of "
                             f"distinct scenario names, got {self.train_scenarios!r}")
        for stage in range(len(self.curriculum)):   # validates the task overrides
            self.train_configs(stage)
        self.eval_config()

    def _check_curriculum(self) -> None:
        stages = self.curriculum
        ok = isinstance(stages, tuple) and len(stages) >= 1 and all(
            isinstance(st, tuple) and len(st) == 2 and isinstance(st[0], (int, float))
            and st[0] > 0 and (st[1] is None or (isinstance(st[1], int) and st[1] >= 1))
            for st in stages)
        if not ok or abs(sum(st[0] for st in stages) - 1.0) > 1e-9:
            raise ValueError(f"invalid field 'curriculum': must be a non-empty tuple of "
                             f"(fraction > 0, max_cycles int >= 1 or None) whose fractions sum "
                             f"to 1, got {stages!r}")

    @property
    def n_envs(self) -> int:
        """Sub-envs of the training VecEnv: ``n_fleets * N`` followers (PPO), one
        centralized env per training scenario (SAC)."""
        if self.view == "shared":
            return self.ppo.n_fleets * self.n_followers
        return len(self.train_scenarios)

    @property
    def rollout_timesteps(self) -> int:
        """The unit SB3 trains in: PPO collects whole rollouts of ``n_fleets x N x n_steps``
        follower steps, SAC ``train_freq`` steps of every env (``n_envs`` timesteps each)."""
        if self.view == "shared":
            return self.n_envs * self.ppo.n_steps
        return self.n_envs * self.sac.train_freq

    @property
    def planned_timesteps(self) -> int:
        """``total_timesteps`` rounded up to whole :attr:`rollout_timesteps`: what a run
        trains (SB3 never stops inside a rollout)."""
        unit = self.rollout_timesteps
        return -(-self.total_timesteps // unit) * unit

    def stage_timesteps(self) -> list[int]:
        """Timesteps of each curriculum stage, whole rollouts each; they add up to
        :attr:`planned_timesteps`. A stage that gets no whole rollout (a very short run) has
        0 and is skipped."""
        rollouts = self.planned_timesteps // self.rollout_timesteps
        edges = np.rint(np.cumsum([0.0] + [st[0] for st in self.curriculum])
                        * rollouts).astype(int)
        return (np.diff(edges) * self.rollout_timesteps).tolist()

    def rounding_note(self) -> str:
        """One line on how the request was rounded to whole rollouts (empty if it was not)."""
        if self.planned_timesteps == self.total_timesteps:
            return ""
        unit, what = self.rollout_timesteps, (
            f"{self.ppo.n_fleets} fleets x {self.n_followers} followers x {self.ppo.n_steps} "
            f"steps" if self.view == "shared"
            else f"{self.n_envs} envs x train_freq {self.sac.train_freq}")
        return (f"{self.algorithm.upper()} trains in whole rollouts of {what} = {unit:,} "
                f"timesteps: {self.total_timesteps:,} requested, {self.planned_timesteps:,} "
                f"trained ({self.planned_timesteps // unit} of them)")

    def _config(self, task: tuple[tuple[str, Any], ...]) -> FleetConfig:
        return make_config(n_followers=self.n_followers, dynamics=self.dynamics, **dict(task))

    def train_configs(self, stage: int = -1) -> list[FleetConfig]:
        """The fleet configurations (one per training scenario) of curriculum stage
        ``stage``."""
        task = dict(self.train_task)
        max_cycles = self.curriculum[stage][1]
        if max_cycles is not None:
            task["max_cycles"] = max_cycles
        return [self._config(tuple({**task, "scenario": scenario}.items()))
                for scenario in self.train_scenarios]

    def eval_config(self) -> FleetConfig:
        """The fleet configuration of the evaluation episodes."""
        return self._config(self.eval_task)

    @property
    def view(self) -> str:
        """``"shared"`` (PPO over the followers) or ``"centralized"`` (SAC)."""
        return "shared" if self.algorithm == "ppo" else "centralized"


# ---------------------------------------------------------------------- environments
def _fleet_counts(n_fleets: int, parts: int) -> list[int]:
    """``n_fleets`` split as evenly as possible into ``parts`` groups (the first get more)."""
    if n_fleets < parts:
        raise ValueError(f"n_fleets ({n_fleets}) must be at least the number of training "
                         f"scenarios ({parts})")
    return [n_fleets // parts + (k < n_fleets % parts) for k in range(parts)]


def make_shared_env(configs: FleetConfig | Sequence[FleetConfig], n_fleets: int, seed: int, *,
                    gamma: float = 0.99, training: bool = True, observation_frame: str = "body"):
    """``n_fleets`` fleets as SB3 sub-envs, one per follower (``fleet_env.sb3_vec_env``),
    split evenly over ``configs`` (e.g. one per scenario, in one rollout), with episode
    statistics (``VecMonitor``, raw rewards), observations in ``observation_frame``
    (:mod:`baselines.policies.features`), actions in [-1, 1] and ``VecNormalize`` (rewards normalised
    only when ``training``)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    import fleet_env
    from baselines.training.vec_wrappers import ConcatVecEnv, MapObservations, UnitActions

    configs = [configs] if isinstance(configs, FleetConfig) else list(configs)
    parts = [fleet_env.sb3_vec_env(num_envs=count, config=cfg)
             for cfg, count in zip(configs, _fleet_counts(n_fleets, len(configs)))]
    venv = parts[0] if len(parts) == 1 else ConcatVecEnv(parts)
    venv.seed(seed)
    venv = VecMonitor(venv)
    if observation_frame != "world":
        layout = EnvSpec.from_env(configs[0]).layout
        venv = MapObservations(venv, FeatureMap(observation_frame, layout))
    return VecNormalize(UnitActions(venv), training=training, norm_obs=True,
                        norm_reward=training, gamma=gamma)


def make_centralized_env(configs: FleetConfig | Sequence[FleetConfig], seed: int, *,
                         gamma: float = 0.99, training: bool = True,
                         observation_frame: str = "body"):
    """One ``gym.make("fleet_env/LeaderFollower-v0")`` per config with ``RescaleAction`` to
    [-1, 1], observations in ``observation_frame`` (``TransformObservation``) and a
    ``Monitor``, in a ``DummyVecEnv`` under ``VecNormalize``."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import fleet_env  # noqa: F401  (registers the id)

    configs = [configs] if isinstance(configs, FleetConfig) else list(configs)
    features = FeatureMap(observation_frame, EnvSpec.from_env(configs[0]).layout)

    def builder(config: FleetConfig):
        def build():
            env = gym.make("fleet_env/LeaderFollower-v0", config=config)
            if observation_frame != "world":
                env = gym.wrappers.TransformObservation(env, features, env.observation_space)
            unit = np.ones(env.action_space.shape, dtype=np.float32)
            return Monitor(gym.wrappers.RescaleAction(env, -unit, unit))
        return build

    venv = DummyVecEnv([builder(cfg) for cfg in configs])
    venv.seed(seed)
    return VecNormalize(venv, training=training, norm_obs=True, norm_reward=training,
                        gamma=gamma)


# ---------------------------------------------------------------------- training
@dataclass(frozen=True)
class TrainResult:
    """Where a run wrote its outputs and what it measured."""

    out: Path
    final: Path                 # the final policy bundle
    best: Path | None           # the best-evaluated policy bundle (None before any eval)
    wall_time: float            # [s] of training, with its evaluations
    timesteps: int              # trained (whole rollouts: ``TrainConfig.planned_timesteps``)
    eval_timesteps: np.ndarray  # (E,)
    eval_returns: np.ndarray    # (E, episodes): per-episode return on the evaluation task
    curve: Path | None


def _bundle_info(config: TrainConfig) -> BundleInfo:
    cfg = config.eval_config()
    return BundleInfo(algorithm=config.algorithm, view=config.view,
                      action_scale=float(action_bounds(cfg)[1][0]),
                      observation_size=EnvSpec.from_env(cfg).layout.size,
                      n_followers=cfg.n_followers, observation_frame=config.observation_frame,
                      env=env_settings(cfg))


def _callbacks(config: TrainConfig, out: Path, train_env, eval_env, info: BundleInfo):
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CallbackList,
        CheckpointCallback,
        EvalCallback,
    )

    class SaveBestBundle(BaseCallback):
        """On a new best evaluation: the model *and* its VecNormalize statistics."""

        def _on_step(self) -> bool:
            save_bundle(out / "best", self.model, info, self.model.get_vec_normalize_env())
            return True

    class Progress(BaseCallback):
        """One bar over the whole run (SB3's own restarts at every curriculum stage and
        counts the stage's request, not the whole rollouts it trains)."""

        def __init__(self, bar) -> None:
            super().__init__()
            self.bar = bar

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

    # SB3 callbacks count env.step calls, each of which is num_envs timesteps
    per_call = train_env.num_envs
    checkpoints = CheckpointCallback(max(1, config.checkpoint_freq // per_call),
                                     str(out / "checkpoints"), name_prefix=config.algorithm,
                                     save_vecnormalize=True)
    episodes = eval_env.num_envs if config.view == "shared" else config.eval_fleets
    evaluation = EvalCallback(eval_env, callback_on_new_best=SaveBestBundle(),
                              n_eval_episodes=episodes,
                              eval_freq=max(1, config.eval_freq // per_call),
                              log_path=str(out / "eval"), deterministic=True, verbose=0)
    bar = progress_bar(total=config.planned_timesteps, enabled=config.progress_bar,
                       desc="timesteps", unit="step", unit_scale=True)
    return CallbackList([checkpoints, evaluation, Progress(bar)]), evaluation, bar


def _evaluate_now(model, evaluation) -> None:
    """An evaluation outside the callback's schedule (before training, after the last
    step), logged into the callback's ``evaluations.npz`` like its own, so that a run
    shorter than ``eval_freq`` still has a learning curve with a start and an end."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    timesteps = int(model.num_timesteps)
    if evaluation.evaluations_timesteps and evaluation.evaluations_timesteps[-1] == timesteps:
        return
    sync_envs_normalization(model.get_env(), evaluation.eval_env)
    returns, lengths = evaluate_policy(model, evaluation.eval_env,
                                       n_eval_episodes=evaluation.n_eval_episodes,
                                       deterministic=True, return_episode_rewards=True)
    evaluation.evaluations_timesteps.append(timesteps)
    evaluation.evaluations_results.append(returns)
    evaluation.evaluations_length.append(lengths)
    Path(evaluation.log_path).parent.mkdir(parents=True, exist_ok=True)
    np.savez(evaluation.log_path, timesteps=evaluation.evaluations_timesteps,
             results=evaluation.evaluations_results, ep_lengths=evaluation.evaluations_length)
    mean = float(np.mean(returns))
    if mean > evaluation.best_mean_reward:
        evaluation.best_mean_reward = mean
        if evaluation.callback_on_new_best is not None:
            evaluation.callback_on_new_best.init_callback(model)
            evaluation.callback_on_new_best.on_step()


def _train_env(config: TrainConfig, stage: int, previous=None):
    """The training VecEnv of a curriculum stage; ``previous`` hands over its
    ``VecNormalize`` statistics."""
    cfg, frame = config.train_configs(stage), config.observation_frame
    if config.view == "shared":
        env = make_shared_env(cfg, config.ppo.n_fleets, config.seed + 1000 * stage,
                              gamma=config.ppo.gamma, observation_frame=frame)
    else:
        env = make_centralized_env(cfg, config.seed + 1000 * stage, gamma=config.sac.gamma,
                                   observation_frame=frame)
    if previous is not None:
        env.obs_rms, env.ret_rms = previous.obs_rms, previous.ret_rms
        previous.close()
    return env


def _eval_env(config: TrainConfig):
    cfg, frame, seed = config.eval_config(), config.observation_frame, config.seed + 10_000
    if config.view == "shared":
        return make_shared_env(cfg, config.eval_fleets, seed, gamma=config.ppo.gamma,
                               training=False, observation_frame=frame)
    return make_centralized_env(cfg, seed, gamma=config.sac.gamma, training=False,
                                observation_frame=frame)


def train(config: TrainConfig, out: str | Path) -> TrainResult:
    """Train as ``config`` says and write everything into ``out`` (see the module docstring).
    Deterministic for a given config and seed on one machine and thread count."""
    import stable_baselines3 as sb3
    import torch

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    train_env, eval_env = _train_env(config, 0), _eval_env(config)
    info = _bundle_info(config)
    algo, kwargs = ((sb3.PPO, config.ppo.model_kwargs()) if config.algorithm == "ppo"
                    else (sb3.SAC, config.sac.model_kwargs()))
    model = algo("MlpPolicy", train_env, seed=config.seed, device="cpu", verbose=0,
                 tensorboard_log=str(out / "tb") if config.tensorboard else None, **kwargs)
    callbacks, evaluation, bar = _callbacks(config, out, train_env, eval_env, info)
    threads = torch.get_num_threads()
    start = time.perf_counter()
    try:
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        _evaluate_now(model, evaluation)          # the untrained policy: where learning starts
        first = True
        for stage, steps in enumerate(config.stage_timesteps()):
            if not steps:
                continue                          # no whole rollout in this stage
            if stage:
                train_env = _train_env(config, stage, previous=train_env)
                model.set_env(train_env)
            model.learn(total_timesteps=steps, callback=callbacks, progress_bar=False,
                        tb_log_name=config.algorithm, reset_num_timesteps=first)
            first = False
        _evaluate_now(model, evaluation)          # and where it ended
    finally:
        bar.close()
        torch.set_num_threads(threads)
    wall = time.perf_counter() - start
    final = save_bundle(out / "final", model, info, train_env)
    steps, returns = read_evaluations(out)
    curve = None
    if len(steps):
        from fleet_env.render.plots import save_figure

        curve = save_figure(plot_learning_curve(steps, returns, label=_label(config)),
                            out / "learning_curve.png")
    best = out / "best" if (out / "best").is_dir() else None
    summary = {"config": _jsonable(asdict(config)), "wall_time_s": wall,
               "requested_timesteps": config.total_timesteps,
               "timesteps": int(model.num_timesteps),
               "rollout_timesteps": config.rollout_timesteps,
               "eval_timesteps": steps.tolist(), "eval_return_mean": returns.mean(axis=1).tolist()
               if len(steps) else []}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    train_env.close()
    eval_env.close()
    return TrainResult(out=out, final=final, best=best, wall_time=wall,
                       timesteps=int(model.num_timesteps), eval_timesteps=steps,
                       eval_returns=returns, curve=curve)


def _label(config: TrainConfig) -> str:
    view = "shared policy" if config.view == "shared" else "centralized"
    return f"{config.algorithm.upper()} ({view}), n = {config.n_followers}, {config.dynamics}"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def read_evaluations(out: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation callback's log of a run folder: timesteps (E,) and per-episode returns
    (E, episodes); empty arrays before the first evaluation."""
    path = Path(out) / "eval" / "evaluations.npz"
    if not path.is_file():
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0))
    with np.load(path) as data:
        return data["timesteps"], data["results"]


def plot_learning_curve(timesteps: np.ndarray, returns: np.ndarray, label: str = "",
                        baselines: dict[str, float] | None = None):
    """Evaluation return (mean over episodes, min-max band) against training timesteps, with
    optional horizontal reference lines ``{label: return}`` (e.g. the thesis controllers)."""
    from matplotlib.figure import Figure  # lazy: matplotlib only when plotting

    timesteps, returns = np.asarray(timesteps), np.asarray(returns, dtype=float)
    if timesteps.ndim != 1 or returns.shape[:1] != timesteps.shape or returns.ndim != 2:
        raise ValueError(f"timesteps must be (E,) and returns (E, episodes), got "
                         f"{timesteps.shape} and {returns.shape}")
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(timesteps, returns.mean(axis=1), marker="o", ms=3, color="C0", label=label or "eval")
    ax.fill_between(timesteps, returns.min(axis=1), returns.max(axis=1), color="C0", alpha=0.2)
    for i, (name, value) in enumerate((baselines or {}).items()):
        ax.axhline(value, color=f"C{i + 1}", ls="--", lw=1.0, label=name)
    ax.set_yscale("symlog", linthresh=100.0)
    ax.set_xlabel("training timesteps")
    ax.set_ylabel("evaluation return per follower")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return fig


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``fleet-env train``."""
    defaults = TrainConfig()
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default=defaults.algorithm)
    parser.add_argument("--n-followers", type=int, default=None,
                        help=f"followers (default: the task's, else {defaults.n_followers})")
    parser.add_argument("--task", choices=sorted(TASKS), default=None,
                        help="a named task of fleet_env.presets (docs/tasks.md): its settings "
                             "for training and evaluation, its scenario as the leader path")
    parser.add_argument("--action-mode", choices=ACTION_MODES, default=None,
                        help="what the policy's action is (docs/action_modes.md; default "
                             "torque)")
    parser.add_argument("--dynamics", choices=DYNAMICS, default=defaults.dynamics)
    parser.add_argument("--timesteps", type=int, default=None,
                        help=f"total timesteps (PPO: follower steps, default "
                             f"{defaults.total_timesteps}; SAC: fleet steps, default 200000), "
                             f"rounded up to whole rollouts (PPO: n-fleets x n-followers x "
                             f"{PPOSettings().n_steps} steps; printed before training)")
    parser.add_argument("--scenario", action="append", choices=SCENARIOS, default=None,
                        help=f"leader path of the training episodes (repeatable: the fleets "
                             f"are split over them); the evaluation runs the first, whole "
                             f"(default: training on {' and '.join(TRAINING_SCENARIOS)}, "
                             f"evaluation on thesis_s2)")
    add_config_overrides(parser)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--eval-freq", type=int, default=None,
                        help=f"timesteps between evaluations (PPO {defaults.eval_freq}, "
                             f"SAC 20000)")
    parser.add_argument("--checkpoint-freq", type=int, default=None,
                        help=f"timesteps between checkpoints (PPO {defaults.checkpoint_freq}, "
                             f"SAC 50000)")
    parser.add_argument("--n-fleets", type=int, default=PPOSettings().n_fleets,
                        help="PPO: fleets trained in parallel (sub-envs = fleets x followers)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads while training (1: fastest for these networks)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")


#: FleetConfig fields with an option of their own (``--set`` must not contradict them), and
#: the training episodes' length, which is the curriculum's.
OPTION_FIELDS = {"scenario": "--scenario", "n_followers": "--n-followers",
                 "dynamics": "--dynamics", "action_mode": "--action-mode",
                 "max_cycles": "the curriculum (TrainConfig)"}


def _tasks(args: argparse.Namespace) -> dict[str, Any]:
    """``train_scenarios``, ``train_task`` and ``eval_task`` of ``--task``, ``--scenario``,
    ``--action-mode`` and ``--set`` (the overrides apply to the training and the evaluation
    episodes; ``--set`` over the task's settings; the task's scenario is the leader path
    unless ``--scenario`` says otherwise)."""
    overrides = list(args.overrides or ())
    own = sorted({OPTION_FIELDS[k] for k, _ in overrides if k in OPTION_FIELDS})
    if own:
        raise UsageError(f"argument --set: use {', '.join(own)} for these fields")
    known = {f.name for f in fields(FleetConfig)} | set(NESTED_KEYWORDS)
    unknown = sorted({k for k, _ in overrides} - known)
    if unknown:
        raise UsageError(f"argument --set: unknown FleetConfig field(s) {unknown} (see "
                         f"fleet_env/config.py)")
    preset = task_overrides(args.task)
    preset.pop("n_followers", None)             # TrainConfig.n_followers (config_from_args)
    scenario = preset.pop("scenario", None)
    if args.action_mode is not None:
        preset["action_mode"] = args.action_mode
    overrides = list(preset.items()) + overrides
    tasks: dict[str, Any] = {}
    if scenario is not None and not args.scenario:
        tasks["train_scenarios"] = (scenario,)
        tasks["eval_task"] = (("scenario", scenario),)
    if args.scenario:
        if len(set(args.scenario)) != len(args.scenario):
            raise UsageError(f"argument --scenario: repeated scenario in {args.scenario}")
        tasks["train_scenarios"] = tuple(args.scenario)
        tasks["eval_task"] = (("scenario", args.scenario[0]),)
    if overrides:
        tasks["train_task"] = tuple({**dict(TRAINING_TASK), **dict(overrides)}.items())
        tasks["eval_task"] = tuple({**dict(tasks.get("eval_task", THESIS_TASK)),
                                    **dict(overrides)}.items())
    return tasks


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of parsed command-line arguments."""
    sac = args.algorithm == "sac"
    tasks = _tasks(args)
    n_followers = args.n_followers or task_overrides(args.task).get(
        "n_followers", TrainConfig.n_followers)
    return TrainConfig(
        **tasks,
        algorithm=args.algorithm, n_followers=n_followers, dynamics=args.dynamics,
        total_timesteps=args.timesteps or (200_000 if sac else TrainConfig.total_timesteps),
        seed=args.seed, eval_freq=args.eval_freq or (20_000 if sac else TrainConfig.eval_freq),
        checkpoint_freq=args.checkpoint_freq or (50_000 if sac
                                                 else TrainConfig.checkpoint_freq),
        progress_bar=not args.no_progress, tensorboard=not args.no_tensorboard,
        threads=args.threads, ppo=PPOSettings(n_fleets=args.n_fleets))


def run(args: argparse.Namespace) -> int:
    """Train with the parsed arguments and report where the policy bundle is."""
    with usage_errors():
        config = config_from_args(args)
    note = config.rounding_note()
    if note:
        print(note)
    result = train(config, args.out)
    returns = result.eval_returns.mean(axis=1)
    print(f"trained {result.timesteps:,} timesteps in {result.wall_time:.0f} s; evaluation "
          f"return per follower (whole {dict(config.eval_task)['scenario']} episodes): "
          f"{returns[0]:.1f} untrained, {returns[-1]:.1f} at the end, best {returns.max():.1f}")
    written = [result.final / "model.zip", result.out / "summary.json"]
    written += [result.curve] if result.curve is not None else []
    written += [result.best / "model.zip"] if result.best is not None else []
    print_written(written)
    return 0


JOB = Job(
    name="train",
    summary="train PPO or SAC (Stable-Baselines3) on the fleet task",
    description="Train PPO (one policy shared by the followers) or SAC (centralized) on the "
                "fleet task; evaluate on the thesis scenario while training and keep the "
                "best policy bundle.",
    examples=["{prog} --out out/ppo --timesteps 200000",
              "{prog} --out out/ppo-vel --action-mode velocity --set hold_time=5",
              "{prog} --out out/ppo-fail --task follower_failure --action-mode residual",
              "{prog} --out out/sac --algorithm sac --dynamics unknown"],
    add_arguments=add_arguments, run=run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m baselines.training.stable_baselines``: the ``train`` job on its own."""
    return JOB.main(argv, prog="python -m baselines.training.stable_baselines")


if __name__ == "__main__":
    sys.exit(main())
