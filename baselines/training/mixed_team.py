"""A mixed team: one learning follower among followers driven by a reference controller.

``gym.make("baselines:baselines/MixedTeam-v0", teammates="pf_fbl_ff", learner=0,
n_followers=3, ...)`` (the ``baselines:`` prefix makes Gymnasium import :mod:`baselines`,
which registers the id; after ``import baselines`` the plain id works too). The id lives in
:mod:`baselines`, not in :mod:`fleet_env`, because its teammates are the reference policies of
this package and ``fleet_env`` never imports ``baselines``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from baselines.policies.protocol import Policy
from baselines.policies.registry import POLICIES, make_policy

ENV_ID = "baselines/MixedTeam-v0"
REWARDS = ("own", "team")


class MixedTeamEnv(gym.Env):
    """One follower of a fleet for a single-agent learner; the others run a reference policy.

    ## Description
    The fleet task of :class:`fleet_env.envs.FleetParallelEnv` (same physics, observations,
    rewards and seeds). Follower ``learner`` takes the agent's actions; every other follower
    is driven by ``teammates`` from its own observation, as in a fleet of reference-controlled
    robots that one new robot joins.

    ## Observation and action spaces
    The learner's: ``Box(12 + 3k,)`` float32 (:class:`fleet_env.tasks.ObservationLayout`) and
    ``Box(-tau_max, tau_max, (2,))`` wheel torques [N m] (wrap with
    ``gymnasium.wrappers.RescaleAction`` for actions in [-1, 1]), or ``Box(-1, 1, (2,))`` in
    the velocity and residual action modes, whose teammates act through the same interface
    (docs/action_modes.md).

    ## Rewards
    ``reward="own"``: the learner's per-agent reward; ``"team"``: the sum over the fleet (the
    centralized id's reward). ``info`` is the learner's per-agent info plus ``team_reward``.

    ## Episode end
    As the fleet's: truncation at the scenario's end or after ``max_cycles`` steps.

    ## Arguments
    ``teammates``: a name of :data:`baselines.POLICIES` (default ``"pf_fbl_ff"``, C1-FF) or a
    :class:`~baselines.policies.protocol.Policy` built for this fleet; ``learner``: the index of the
    learning follower; ``reward``: ``"own"`` or ``"team"``; ``render_mode``/``render_config``
    and every :class:`fleet_env.config.FleetConfig` field as keyword arguments (or
    ``config=``).

    ## Seeding
    ``reset(seed=s)`` resets the fleet with ``s`` and the teammates' policy with ``s`` (as a
    PettingZoo loop would); ``reset()`` continues the fleet's stream and draws the teammates'
    seed from the env's ``np_random``.

    ## Version history
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, teammates: str | Policy = "pf_fbl_ff", learner: int = 0,
                 reward: str = "own", render_mode: str | None = None, **kwargs: Any) -> None:
        import fleet_env

        self._fleet = fleet_env.parallel_env(render_mode=render_mode, **kwargs)
        self.config = self._fleet.config
        agents = self._fleet.possible_agents
        if not isinstance(learner, (int, np.integer)) or not 0 <= learner < len(agents):
            raise ValueError(f"learner must be a follower index in [0, {len(agents) - 1}], "
                             f"got {learner!r}")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        if isinstance(teammates, str):
            if teammates not in POLICIES:
                raise ValueError(f"unknown teammates policy {teammates!r}; available: "
                                 f"{list(POLICIES)}")
            teammates = make_policy(teammates, self._fleet)
        elif not isinstance(teammates, Policy):
            raise TypeError(f"teammates must be a policy name or a baselines Policy, got "
                            f"{type(teammates).__name__}")
        elif tuple(teammates.agents) != tuple(agents):
            raise ValueError(f"the teammates policy acts for {list(teammates.agents)}, the "
                             f"fleet has {agents}")
        self.teammates = teammates
        self.learner = agents[int(learner)]
        self.reward_mode = reward
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.control_dt}
        self.observation_space = self._fleet.observation_space(self.learner)
        self.action_space = self._fleet.action_space(self.learner)
        self._observations: dict[str, np.ndarray] | None = None

    @property
    def fleet(self):
        """The PettingZoo ParallelEnv behind this view."""
        return self._fleet

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self._fleet.reset(seed=seed, options=options)
        team_seed = seed if seed is not None else int(self.np_random.integers(2**63))
        self.teammates.reset(team_seed)
        self._observations = observations
        return observations[self.learner], dict(infos[self.learner])

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._observations is None:
            raise RuntimeError("step() called before reset() or after the episode ended; "
                               "call reset() first")
        actions = self.teammates.act(self._observations)
        actions[self.learner] = action
        observations, rewards, terminations, truncations, infos = self._fleet.step(actions)
        team = float(sum(rewards.values()))
        terminated = bool(terminations[self.learner])
        truncated = bool(truncations[self.learner])
        self._observations = None if terminated or truncated else observations
        info = {**infos[self.learner], "team_reward": team}
        reward = float(rewards[self.learner]) if self.reward_mode == "own" else team
        return observations[self.learner], reward, terminated, truncated, info

    def render(self):
        return self._fleet.render()

    def close(self) -> None:
        self._fleet.close()


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent; done on ``import baselines``)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="baselines.training.mixed_team:MixedTeamEnv")
