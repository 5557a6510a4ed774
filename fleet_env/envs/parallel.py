"""PettingZoo ParallelEnv view of the fleet (and its AEC conversion)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from fleet_env import agent_leader
from fleet_env.actions import ACTION_FIELDS, action_bounds
from fleet_env.config import LEADER_AGENT, FleetConfig, make_config
from fleet_env.envs.episode import INFO_KEYS, SingleEpisode
from fleet_env.envs.rendering import RenderingMixin
from fleet_env.envs.validation import as_torque, stack_action_dict
from fleet_env.scenarios import TrackSpec, path_length


class FleetParallelEnv(RenderingMixin, ParallelEnv):
    """Leader-follower formation keeping, thesis scenarios, as a PettingZoo ParallelEnv.

    ## Description
    A leader (a kinematic car) drives a thesis path (SPEC §7.1); ``n_followers`` dynamic
    differential-drive robots (SPEC §1.3: mass, inertia, CoM offset ``d``) must hold the
    regular polygon of side ``L`` (circumradius ``r = L/(2 sin(pi/n))``) around the leader's
    *estimated* pose, using wheel torques.

    ## Agents
    ``follower_0 ... follower_{n-1}``, all acting simultaneously every ``control_dt``
    (default 0.05 s = 5 RK4 substeps of 0.01 s, zero-order-hold torques). With fleet
    management (``failures``, ``arrivals``, ``failure_rate``; docs/fleet_management.md) an
    agent whose robot fails terminates and leaves ``agents``, and an arriving agent joins
    them mid-episode.

    ## Action space
    Per ``action_mode`` (docs/action_modes.md, :mod:`fleet_env.actions`), ``(2,)`` float32:

    | ``action_mode`` | action | bounds | to torques |
    |---|---|---|---|
    | ``"torque"`` (default) | ``[tau_R, tau_L]`` [N m] | ``+/- 5`` | itself |
    | ``"velocity"`` | ``[v, omega] / velocity_limits`` | ``+/- 1`` | FBL (4.5), nominal model |
    | ``"residual"`` | ``delta_tau / residual_scale`` | ``+/- 1`` | ``tau_ref + scale * a`` |

    Velocity: ``nu_cmd = a * velocity_limits`` (1.5 m/s, 2 rad/s) tracked by
    ``u = velocity_gain (nu_cmd - nu)`` through (4.5); residual: ``tau_ref`` of the reference
    controller ``residual_policy`` (C2), ``residual_scale`` 1 N m.

    Finite out-of-range torques are clipped to the torque limit (counted in
    ``infos["clipped_torques"]``), finite normalised actions to [-1, 1]; NaN/inf, wrong
    shapes, values that are not real numbers (bool, complex, strings, objects) and unknown or missing agents raise
    ``ValueError``/``TypeError`` naming the agent, and leave the state unchanged. The AEC view
    (:func:`env`) checks each action at its agent's turn and takes ``None`` for done agents.

    ## Observation space
    ``Box(float32)`` of size ``12 + 3k`` (k = ``n_neighbors``), decentralized, world frame,
    relative to the leader estimate; the layout is :class:`fleet_env.tasks.ObservationLayout`:
    own position relative to the leader estimate, ``cos/sin`` of own heading, own ``(v, omega)``,
    the leader estimate's velocity and acceleration, the k nearest followers within
    ``sensing_range`` (offsets, nearest first) with a validity mask, then ``r`` and ``L``;
    slot formations add the assigned slot ``[active, s_x, s_y]``, an imperfect leader link
    the age of the leader message the observation is built from (docs/fleet_management.md).
    ``state()`` returns the global state (``6n + 12`` floats) for centralized critics.

    ## Rewards
    Per follower: ``-potential_weight * (V_c(d_ci) + 1/2 sum_j V_a(d_ij))`` (its share of the
    once-counted formation potential U of SPEC §3.1 with gains ``center_gain``/``agent_gain``,
    i.e. ``config.potential``)
    ``- effort_weight * ||tau||^2 - collision_penalty * collisions``. Each term is also in
    ``infos`` (``reward_potential``, ``reward_effort``, ``reward_collision``).

    ## Infos (python floats, per agent)
    ``radius_error``, ``spacing_error``, ``shape_error`` (rotation invariant, SPEC §7.3),
    ``min_pair_distance``, ``leader_estimate_error`` (||x_c - x_c_hat||), ``leader_nees`` (the
    leader's pose NEES, 0 with truth localization), ``map_size`` (landmarks mapped),
    ``kinetic_energy`` (1/2 nu^T M_bar nu, true parameters), ``potential_energy`` (its share
    of U), ``formation_error`` (distance to the assigned slot, or the polygon's shape error),
    ``live_followers``, ``broadcast_age`` [s], the reward terms, ``collisions`` and
    ``clipped_torques`` (0.0 after a reset: the keys are the same after a reset and a step).

    ## Starting state
    A ring about the scenario's start centre (SPEC §7.1), jittered by
    ``start_jitter``/``start_heading_jitter``, at rest. No follower starts in collision: the
    ring's radius is ``start_radius`` (0.5 m), or larger when neighbours would start closer
    than ``collision_distance + start_jitter`` (``config.start_ring_radius``: n >= 6 with the
    defaults, 0.55 m at n = 6, 1.06 m at n = 12); a grown ring's centre moves away from the
    leader until the ring is ``collision_distance`` from it, and a jittered start within
    ``collision_distance`` of another follower or of the leader is redrawn (n = 3..5: the same
    starts as without these rules whenever they were clear). ``reset(options=...)`` accepts
    ``follower_poses`` (n, 3) [x, y, theta] (positions within ``observation_position_limit``
    of the leader's start in x and y) and ``follower_velocities`` (n, 2) [v, omega], finite; a
    near miss of these keys (``"poses"``, ``"Follower_poses"``) raises ``ValueError``, other
    keys are ignored. ``seed``: a non-negative int, a numpy integer scalar or None.

    ## Episode end
    Truncation for all agents at the scenario's end (or after ``max_cycles`` steps). No agent
    terminates early unless ``terminate_on_collision=True``, which ends the episode for all at
    the first collision, or a follower runs out of control (``|v|`` or ``|omega|`` above
    ``runaway_speed``, 25 by default), which ends it for all too.

    ## The leader agent
    With ``leader_mode="agent"`` (docs/leader.md) ``"leader"`` is the last of
    ``possible_agents``: its action ``[speed, steering]`` in [-1, 1]^2 (finite values outside
    clipped; NaN/inf, wrong shapes and non-numbers raise naming ``"leader"``) is the speed
    ``(a_0 + 1)/2 * leader_max_speed`` [m/s] and the steering angle ``a_1 * max_steering``
    [rad] of its car for the step; its observation (11,) float32 is
    :data:`fleet_env.agent_leader.OBSERVATION_FIELDS`; its reward
    ``leader_progress_weight * ds - leader_error_weight * mean formation_error``; its
    ``infos``: ``progress`` (ds [m]), ``path_position`` [m], ``reward_progress``,
    ``reward_formation``, ``leader_estimate_error`` [m] and ``map_size``. It ends with the
    followers.

    ## Arguments
    Every field of :class:`fleet_env.config.FleetConfig` as a keyword argument, or
    ``config=FleetConfig(...)``; ``task``: a named task of :data:`fleet_env.presets.TASKS`
    (docs/tasks.md) whose settings the other keywords override; ``render_mode``
    (``"human"``: a pygame window, headless with ``SDL_VIDEODRIVER=dummy``; ``"rgb_array"``:
    frames (H, W, 3) uint8, no display needed) at ``metadata["render_fps"] = 1 / control_dt``; ``render_config``: a
    :class:`fleet_env.render.RenderConfig` (size, view, layers, colours, controller name).

    ## Version history
    Ids are bumped when the dynamics, rewards or observations change (CHANGELOG.md).

    * ``fleet_env/LeaderFollower-v0`` (fleet_env 0.1.0): initial release, the thesis task.
      The fleet-management observation entries (slot block, broadcast age) are absent by
      default, so its observations are those of the thesis task.
    * ``leader_mode="agent"`` (issue 14, docs/leader.md): ``"leader"`` joins the agents,
      last; ParallelEnv and AEC only (the fixed-shape views refuse it).
    * The named tasks (``fleet_env/ShapeSwitching-v0``, ``FollowerFailure-v0``,
      ``FollowerArrival-v0``, ``LossyLink-v0``; :data:`fleet_env.presets.TASKS`): new in
      0.1.0, each card has its own history.
    """

    metadata = {"name": "fleet_leader_follower_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": 20, "is_parallelizable": True}

    def __init__(self, config: FleetConfig | None = None, render_mode: str | None = None,
                 render_config: Any = None, **kwargs: Any) -> None:
        self.config = make_config(config, **kwargs)
        self._init_rendering(render_mode, render_config, self.config.control_dt)
        self._episode = SingleEpisode(self.config)
        self.possible_agents = list(self.config.agents)
        self.agents: list[str] = []
        self._finished: set[str] = set()
        low, high = self._episode.sim.layout.bounds()
        action_low, action_high = action_bounds(self.config)
        self._action_fields = ACTION_FIELDS[self.config.action_mode]
        self.observation_spaces = {a: spaces.Box(low, high, dtype=np.float32)
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(action_low, action_high, dtype=np.float32)
                              for a in self.possible_agents}
        self._leader = self._episode.sim.agent_leader
        if self._leader is not None:
            self._add_leader_agent()
        self.state_space = spaces.Box(-np.inf, np.inf, (self._episode.sim.state_size,),
                                      dtype=np.float32)

    def _add_leader_agent(self) -> None:
        """``"leader"``'s spaces (docs/leader.md), appended after the followers."""
        self.possible_agents.append(LEADER_AGENT)
        low, high = agent_leader.observation_bounds(
            self.config, path_length(TrackSpec.of(self.config)))
        self._leader_bounds = low, high
        self.observation_spaces[LEADER_AGENT] = spaces.Box(low, high, dtype=np.float32)
        self.action_spaces[LEADER_AGENT] = spaces.Box(*agent_leader.leader_action_bounds(),
                                                      dtype=np.float32)

    def _leader_view(self, table: np.ndarray, step: agent_leader.LeaderStep | None
                     ) -> tuple[np.ndarray, float, dict[str, float]]:
        """The leader's observation, reward and infos from the followers' evaluation
        ``table`` (N, C) and the leader's step (None after a reset)."""
        errors = table[:, INFO_KEYS.index("formation_error")]
        leader = self._leader
        obs = leader.observation(errors, *self._leader_bounds)
        step = step or agent_leader.LeaderStep(0.0, 0.0)
        weighted = self.config.leader_progress_weight * step.progress
        k = leader.step
        infos = {"progress": step.progress, "path_position": leader.path_position,
                 "reward_progress": weighted, "reward_formation": step.reward - weighted,
                 "leader_estimate_error": float(leader.estimate.position_error[k]),
                 "map_size": float(leader.estimate.map_size[k])}
        return obs, step.reward, infos

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self.observation_spaces:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    @property
    def last_torques(self) -> np.ndarray | None:
        """The wheel torques (N, 2) [N m] of the last step, before clipping (in the velocity
        and residual action modes: what the action interface made of the actions)."""
        return self._episode.last_torques

    @property
    def simulator(self):
        """The batched core (B = 1) behind this view, for controllers and rendering."""
        return self._episode.sim

    @property
    def leader_pose(self) -> np.ndarray:
        """The leader's true pose now, (3,) float64 ``[x, y, theta]`` [m, m, rad]: its
        rear-axle centre x_c (the formation centre) and heading phi at the current step
        (simulator truth: the followers never observe it). A copy."""
        return self._episode.sim.leader_poses()[0]

    @property
    def leader_estimate(self) -> np.ndarray:
        """The leader's own estimate of that pose now, (3,) float64 ``[x, y, theta]``
        [m, m, rad] (its EKF-SLAM estimate with ``localization="ekf_slam"``, the truth with
        ``"truth"``): the x_c_hat the followers' observations are relative to. A copy."""
        return self._episode.sim.estimate_poses()[0]

    @property
    def obstacles(self) -> np.ndarray:
        """The obstacle discs now, (M, 3) float64 ``[x, y, radius]`` [m] (docs/obstacles.md:
        the static ones, then the moving ones at their current position; padding rows have
        radius 0). A copy."""
        return self._episode.sim.world.discs[0].copy()

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, float]]]:
        result = self._episode.reset(seed, options)
        self.agents = self._episode.live_agents()
        self._finished: set[str] = set()     # agents whose robots failed this episode
        obs = result.observations[0]
        _, infos = self._episode.rewards_and_infos(result, stepped=False)
        self._render_human()
        if self._leader is not None:
            self.agents.append(LEADER_AGENT)
            leader_obs, _, leader_infos = self._leader_view(result.table[0], None)
            followers = self.agents[:-1]
            return ({**dict(zip(followers, obs)), LEADER_AGENT: leader_obs},
                    {**dict(zip(followers, infos)), LEADER_AGENT: leader_infos})
        if self._episode.managed:
            index = self._episode.index
            return ({a: obs[index[a]] for a in self.agents},
                    {a: infos[index[a]] for a in self.agents})
        return ({a: obs[i] for i, a in enumerate(self.agents)},
                {a: infos[i] for i, a in enumerate(self.agents)})

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called before reset() or after the episode ended; "
                               "call reset() first")
        if self._episode.managed:
            return self._managed_step(actions)
        if self._leader is not None:
            return self._leader_step(actions)
        result = self._episode.step(stack_action_dict(actions, self.agents,
                                                      self._action_fields))
        obs = result.observations[0]
        rewards, infos = self._episode.rewards_and_infos(result, stepped=True)
        terminated, truncated = result.ends[:, 0].tolist()
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        self._render_human()
        return (dict(zip(agents, obs)), dict(zip(agents, rewards)),
                dict.fromkeys(agents, terminated), dict.fromkeys(agents, truncated),
                dict(zip(agents, infos)))

    def _leader_step(self, actions: dict[str, Any]):
        """A step with the leader agent: every action is checked first (nothing changes on
        a bad one), then the leader drives and its bank row is written, then the followers
        step and are evaluated against it."""
        if not isinstance(actions, dict) or LEADER_AGENT not in actions:
            missing = LEADER_AGENT if isinstance(actions, dict) else "all"
            stack_action_dict(actions, self.agents, self._action_fields)   # names the error
            raise ValueError(f"missing actions for agent(s) [{missing!r}]; every live agent "
                             f"must act")
        followers = self.agents[:-1]
        command = agent_leader.command_from_action(
            as_torque(LEADER_AGENT, actions[LEADER_AGENT], agent_leader.ACTION_FIELDS),
            self.config.leader_max_speed, self._leader.params)
        torques = stack_action_dict({a: v for a, v in actions.items() if a != LEADER_AGENT},
                                    followers, self._action_fields)
        if not np.isfinite(torques).all():   # raise before the leader moves
            for agent in followers:
                as_torque(agent, actions[agent], self._action_fields)
        progress = self._episode.sim.drive_leader(*command)
        result = self._episode.step(torques)
        obs, table = result.observations[0], result.table[0]
        rewards, infos = self._episode.rewards_and_infos(result, stepped=True)
        step = self._leader.reward(progress, table[:, INFO_KEYS.index("formation_error")])
        leader_obs, leader_reward, leader_infos = self._leader_view(table, step)
        terminated, truncated = result.ends[:, 0].tolist()
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        self._render_human()
        return ({**dict(zip(followers, obs)), LEADER_AGENT: leader_obs},
                {**dict(zip(followers, rewards)), LEADER_AGENT: leader_reward},
                dict.fromkeys(agents, terminated), dict.fromkeys(agents, truncated),
                {**dict(zip(followers, infos)), LEADER_AGENT: leader_infos})

    def _managed_step(self, actions: dict[str, Any]):
        """A step with fleet management: the live agents act (actions of agents that failed
        in earlier steps are ignored, as PettingZoo's conversions do; an agent that has not
        arrived yet may not act); an agent whose robot failed in this step is terminated and
        leaves ``agents``; an agent that arrived joins them and
        gets its first observation and reward (its potential share at the entry point) in
        this step's dicts (docs/fleet_management.md)."""
        episode = self._episode
        acting = self.agents
        if self._finished and isinstance(actions, dict):   # a failed agent's action: ignored
            actions = {a: v for a, v in actions.items() if a not in self._finished}
        result = episode.step(episode.fleet_torques(
            stack_action_dict(actions, acting, self._action_fields), acting))
        live = episode.live_agents()
        arrived = [a for a in live if a not in acting]
        rewards, infos = episode.rewards_and_infos(result, stepped=True)
        terminated, truncated = result.ends[:, 0].tolist()
        obs, index = result.observations[0], episode.index
        reported = acting + arrived
        live_set = set(live)
        self._finished.update(a for a in acting if a not in live_set)
        self.agents = [] if terminated or truncated else live
        self._render_human()
        return ({a: obs[index[a]] for a in reported}, {a: rewards[index[a]] for a in reported},
                {a: terminated or a not in live_set for a in reported},
                dict.fromkeys(reported, truncated), {a: infos[index[a]] for a in reported})

    def state(self) -> np.ndarray:
        """Global state: per follower [x - x_c_hat, y - y_c_hat, cos, sin, v, omega], then the
        leader's true-minus-estimated position, cos/sin of its estimated heading, its estimated
        velocity and acceleration, r, L, the episode duration [s] and the elapsed fraction."""
        return self._episode.sim.global_state()[0].astype(np.float32)


def parallel_env(**kwargs: Any) -> FleetParallelEnv:
    """The fleet as a PettingZoo ParallelEnv; keyword arguments are ``FleetConfig`` fields."""
    return FleetParallelEnv(**kwargs)


class FleetAECEnv(parallel_to_aec_wrapper):
    """PettingZoo's AEC conversion of :class:`FleetParallelEnv` that checks each action at its
    agent's own turn: a bad action raises there, naming the agent, and is not buffered (the
    env stays usable); a done agent must be stepped with ``None``, as the AEC API requires."""

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            if action is not None:
                raise ValueError(f"{agent!r} is done (terminated or truncated): step it with "
                                 f"None, as the AEC API requires, got {action!r}")
        else:
            fields = (agent_leader.ACTION_FIELDS if agent == LEADER_AGENT
                      else self.env._action_fields)
            action = as_torque(agent, action, fields)
        super().step(action)


def env(**kwargs: Any) -> OrderEnforcingWrapper:
    """The fleet as a PettingZoo AEC env (:class:`FleetAECEnv` of :func:`parallel_env`, in
    PettingZoo's order-enforcing wrapper as ``parallel_to_aec`` gives it)."""
    return OrderEnforcingWrapper(FleetAECEnv(parallel_env(**kwargs)))
