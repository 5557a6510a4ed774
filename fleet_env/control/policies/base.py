"""The base of the thesis's reference controllers as batched policies over observations.

:class:`EnvSpec` is what a policy may know of its env (the static task, never the simulator's
state); :class:`BatchedPolicy` gives a batched control law seeding, validation, the PettingZoo
dict form and the env's action interface (``EnvSpec.action_mode``, docs/action_modes.md):
every law computes wheel torques, and :meth:`BatchedPolicy.act_batch` emits the action that
the env turns back into those torques:

* ``"torque"``: the torques (saturated to the torque limit);
* ``"velocity"``: the command of :func:`fleet_env.control.equivalent_velocity_command`
  (the inverse of the env's velocity loop), normalised by ``velocity_limits`` and clipped to
  [-1, 1], so the env applies the same torques while the command lies within the limits;
* ``"residual"``: zero when the policy is the env's ``residual_policy`` with its default
  settings (:meth:`BatchedPolicy.law_settings` equal); otherwise ``(tau - tau_ref) /
  residual_scale`` clipped to [-1, 1], with ``tau_ref`` from its own copy of the env's
  reference controller reset with the same seeds (so the env applies ``tau`` while
  ``|tau - tau_ref| <= residual_scale``).

The protocol every policy follows is :class:`baselines.policies.protocol.Policy`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fleet_env.config import FleetConfig, RobotParams
from fleet_env.control import equivalent_velocity_command, is_present
from fleet_env.control.avoidance import AvoidanceGains, avoidance_force
from fleet_env.tasks import ObservationLayout, observation_layout
from fleet_env.world import ObstacleWorld


@dataclass(frozen=True)
class EnvSpec:
    """Everything a policy may know about its environment: the static task description, never
    the simulator's state.

    Attributes
    ----------
    agents : agent names in observation order
    control_dt : control period [s]; torque_limit : per-wheel bound [N m]
    radius, side : circumradius r and polygon side L [m]
    layout : the observation layout (:class:`fleet_env.tasks.ObservationLayout`)
    robot : the *nominal* Table 3.1 parameters (what a model-based controller assumes)
    agents_may_leave : followers may fail or arrive during an episode (issue 12): then
        :meth:`BatchedPolicy.act` takes the observations of the agents present (PettingZoo's
        ``env.agents``) and acts for those only
    action_mode, velocity_limits, velocity_gain, residual_policy, residual_scale : the env's
        action interface (the :class:`~fleet_env.config.FleetConfig` fields of those names)
    world : the obstacle block of the config (:class:`~fleet_env.world.ObstacleWorld`: whether
        there are obstacles, the follower sensor and its block)
    body_radius : the followers' body disc [m] (``world.body_radius``, else half
        ``collision_distance``), the clearance's offset in the obstacle repulsion
    """

    agents: tuple[str, ...]
    control_dt: float
    torque_limit: float
    radius: float
    side: float
    layout: ObservationLayout
    robot: RobotParams
    agents_may_leave: bool = False
    action_mode: str = "torque"
    velocity_limits: tuple[float, float] = (1.5, 2.0)
    velocity_gain: float = 20.0
    residual_policy: str = "nn_adaptive"
    residual_scale: float = 1.0
    world: ObstacleWorld = ObstacleWorld()
    body_radius: float = 0.25

    def for_torques(self) -> "EnvSpec":
        """This spec with ``action_mode="torque"`` (a policy that emits wheel torques)."""
        return replace(self, action_mode="torque")

    @classmethod
    def from_env(cls, env: Any) -> "EnvSpec":
        """From a fleet env (ParallelEnv, AEC, centralized Gymnasium env, wrapped or not) or
        a :class:`~fleet_env.config.FleetConfig` (an ``EnvSpec`` is returned as it is)."""
        if isinstance(env, EnvSpec):
            return env
        config = _config_of(env)
        layout = observation_layout(config)     # the env's: slot block, message age
        slots, link = layout.slots, layout.link
        fleet = config.fleet
        may_leave = bool(fleet.failures or fleet.arrivals or fleet.failure_rate > 0)
        space = getattr(env, "observation_space", None)
        if callable(space) and getattr(env, "possible_agents", None):
            size = space(env.possible_agents[0]).shape[0]
            if size != layout.size:
                raise ValueError(f"observation size {size} does not match the layout "
                                 f"({layout.size} for n_neighbors={config.n_neighbors}, "
                                 f"slots={slots}, link={link})")
        return cls(agents=config.agents, control_dt=config.control_dt,
                   torque_limit=config.robot.torque_limit, radius=config.circumradius,
                   side=config.formation_side, layout=layout, robot=config.robot,
                   agents_may_leave=may_leave, action_mode=config.action_mode,
                   velocity_limits=config.velocity_limits, velocity_gain=config.velocity_gain,
                   residual_policy=config.residual_policy,
                   residual_scale=config.residual_scale, world=config.world,
                   body_radius=(config.collision_distance / 2.0
                                if config.world.body_radius is None
                                else config.world.body_radius))


def _config_of(env: Any) -> FleetConfig:
    if isinstance(env, FleetConfig):
        return env
    for candidate in (env, getattr(env, "unwrapped", None)):
        config = getattr(candidate, "config", None)
        if isinstance(config, FleetConfig):
            return config
    raise TypeError(f"expected a fleet_env environment or a FleetConfig, got "
                    f"{type(env).__name__}")


def _field_names(layout: ObservationLayout) -> list[str]:
    names = ["relative_position.x", "relative_position.y", "heading.cos", "heading.sin",
             "body_velocity.v", "body_velocity.omega", "leader_velocity.x", "leader_velocity.y",
             "leader_acceleration.x", "leader_acceleration.y"]
    for k in range(layout.n_neighbors):
        names += [f"neighbors[{k}].x", f"neighbors[{k}].y"]
    names += [f"neighbor_mask[{k}]" for k in range(layout.n_neighbors)]
    names += ["circumradius", "side"]
    if layout.slots:
        names += ["slot.active", "slot.x", "slot.y"]
    if layout.link:
        names += ["broadcast_age"]
    if layout.sensor == "lidar":
        names += [f"lidar[{j}]" for j in range(layout.lidar_beams)]
    if layout.sensor == "nearest":
        for k in range(layout.nearest_obstacles):
            names += [f"obstacles[{k}].x", f"obstacles[{k}].y"]
        names += [f"obstacle_mask[{k}]" for k in range(layout.nearest_obstacles)]
    return names


def _seed_list(seed: int | Sequence[int | None] | None) -> list[int | None]:
    if seed is None or isinstance(seed, (int, np.integer)):
        return [None if seed is None else int(seed)]
    seeds = list(seed)
    if not seeds:
        raise ValueError("reset(seed) needs at least one seed for a batched reset")
    return [None if s is None else int(s) for s in seeds]


class BatchedPolicy:
    """Base of the reference policies: seeding, batching, validation and the dict form.

    Subclasses implement :meth:`_allocate` (state arrays for B envs), :meth:`_reset_env`
    (one env's episode start) and :meth:`_torques` (the batched law on unpacked
    observations; ``view["present"]`` (B, N) is False for the all-zero observation of an
    absent or failed follower, whose torque is then replaced by zero). Actions are
    saturated to the torque limit (the actuator bound is part of the controller, so actions
    always lie in the action space).

    Obstacle avoidance (issue 13, docs/obstacles.md): with an ``obstacles`` source
    (:mod:`fleet_env.control.policies.obstacles`, called as ``obstacles(obs, view)``) the
    view gains ``obstacle_offsets`` (B, N, P, 2) and ``obstacle_mask`` (B, N, P), and
    :meth:`_obstacle_force` gives the FIRAS repulsion of ``avoidance`` that the laws add to
    ``-grad U``; without a source nothing changes.
    """

    name = "policy"
    decentralized = True   # each follower acts from its own observation only

    def __init__(self, spec: EnvSpec, *, obstacles: Any = None,
                 avoidance: AvoidanceGains | None = None) -> None:
        self.spec = spec
        self.obstacles = obstacles
        self.avoidance = (avoidance or AvoidanceGains()) if obstacles is not None else None
        self.agents = spec.agents
        self.num_envs = 0
        self._fields = _field_names(spec.layout)
        self._seed_source = np.random.default_rng()
        self._reference: BatchedPolicy | None = None   # residual mode, another law
        self._same_as_reference = False

    def law_settings(self) -> tuple:
        """What fixes the law (name, gains, options): two policies with equal settings act
        alike on the same observations and seeds."""
        return (self.name, *self.avoidance_settings())

    @property
    def obstacle_knowledge(self) -> str:
        """Where the law learns the obstacles: ``"map"``, ``"sensor"`` or ``"none"``."""
        return "none" if self.obstacles is None else self.obstacles.knowledge

    def bind_obstacle_map(self, provider: Callable[[], tuple[np.ndarray, np.ndarray]]) -> None:
        """Give an ``obstacle_knowledge="map"`` policy made from a config its simulator's map
        (``provider``: e.g. :meth:`fleet_env.sim.FleetSimulator.known_obstacles`); a policy
        with another knowledge ignores it."""
        if getattr(self.obstacles, "knowledge", None) == "map":
            self.obstacles.provider = provider

    def avoidance_settings(self) -> tuple:
        """``()`` without avoidance, else ``(obstacle_knowledge, AvoidanceGains)`` (a part of
        :meth:`law_settings`)."""
        return () if self.obstacles is None else (self.obstacle_knowledge, self.avoidance)

    def _obstacle_force(self, view: dict[str, np.ndarray], gradient: np.ndarray,
                        shift: np.ndarray | None = None) -> np.ndarray:
        """``gradient`` (B, N, 2), the formation's grad U, with the obstacles' force taken
        off: the repulsion and its circulation turned along ``-gradient``
        (:func:`~fleet_env.control.avoidance.avoidance_force`) on each follower, or at the
        point ``p + shift`` (``shift`` (B, N, 2) [m], e.g. a virtual agent's ``p_d - p``);
        ``gradient`` itself without avoidance."""
        if self.obstacles is None:
            return gradient
        offsets = view["obstacle_offsets"]
        if shift is not None:   # o - (p + shift)
            offsets = offsets - shift[..., None, :]
        return gradient - avoidance_force(offsets, view["obstacle_mask"], self.spec.body_radius,
                                          self.avoidance, -gradient)

    def _residual_reference(self) -> BatchedPolicy | None:
        """The env's residual reference controller, when this policy is another law (built
        on first use: subclasses set their name and gains after this base's init)."""
        if self.spec.action_mode != "residual" or self._same_as_reference:
            return None
        if self._reference is None:
            from fleet_env.control.policies.obstacles import reference_knowledge
            from fleet_env.control.policies.registry import make_policy  # it imports this

            # the env's reference (fleet_env.actions), which knows what its follower senses
            reference = make_policy(self.spec.residual_policy, self.spec.for_torques(),
                                    obstacle_knowledge=reference_knowledge(self.spec.world))
            if reference.law_settings() == self.law_settings():
                self._same_as_reference = True
                return None
            self._reference = reference
        return self._reference

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | Sequence[int | None] | None = None) -> None:
        """Start episodes in ``len(seeds)`` sub-environments (one for an int or ``None``)."""
        seeds = _seed_list(seed)
        self._seed_source = np.random.default_rng(
            None if None in seeds else np.random.SeedSequence(seeds))
        self.num_envs = len(seeds)
        self._allocate(self.num_envs)
        reference = self._residual_reference()
        if reference is not None:
            reference.reset(seeds)
        self.reset_envs(range(self.num_envs), seeds)

    def reset_envs(self, indices: Iterable[int], seeds: Sequence[int | None] | None = None
                   ) -> None:
        """Restart the episodes of some sub-environments; without seeds, each draws a fresh
        seed from the generator made in :meth:`reset`."""
        indices = [int(i) for i in indices]
        if self.num_envs == 0:
            raise RuntimeError("reset(seed) must be called before reset_envs()")
        if seeds is None:
            seeds = self._seed_source.integers(0, 2**63, size=len(indices)).tolist()
        if len(seeds) != len(indices):
            raise ValueError(f"reset_envs got {len(indices)} indices but {len(seeds)} seeds")
        for index, seed in zip(indices, seeds):
            if not 0 <= index < self.num_envs:
                raise ValueError(f"env index {index} out of range for {self.num_envs} envs")
            self._reset_env(index, np.random.default_rng(seed))
        if self._reference is not None:
            self._reference.reset_envs(indices, seeds)

    # ------------------------------------------------------------------ acting
    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """PettingZoo form: ``{agent: obs (D,)}`` -> ``{agent: action (2,)}``."""
        if not isinstance(observations, Mapping):
            raise TypeError(f"observations must be a dict {{agent: obs}}, got "
                            f"{type(observations).__name__}")
        unknown = sorted(set(observations) - set(self.agents))
        missing = [a for a in self.agents if a not in observations]
        if unknown or (missing and not self.spec.agents_may_leave):
            raise ValueError(f"observations must hold every agent {list(self.agents)}: "
                             f"unknown {unknown}, missing {missing}")
        size = self.spec.layout.size
        rows = []
        for agent in self.agents:
            if agent not in observations:   # failed or not yet arrived: absent (all zeros)
                rows.append(np.zeros(size))
                continue
            row = np.asarray(observations[agent], dtype=np.float64)
            if row.shape != (size,):
                raise ValueError(f"observation of {agent!r} must have shape ({size},), got "
                                 f"{row.shape}")
            rows.append(row)
        torques = self.act_batch(np.stack(rows)[None])[0].astype(np.float32)
        return {agent: torques[i] for i, agent in enumerate(self.agents)
                if agent in observations}

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Batched form: observations (B, N, D) -> actions (B, N, 2) in the env's action mode
        (wheel torques [N m] in torque mode)."""
        obs = np.asarray(observations, dtype=np.float64)
        expected = (self.num_envs, len(self.agents), self.spec.layout.size)
        if self.num_envs == 0:
            raise RuntimeError(f"{self.name}: call reset(seed) before acting")
        if obs.shape != expected:
            raise ValueError(f"{self.name}: observations must have shape (B, N, D) = "
                             f"{expected} (B from reset), got {obs.shape}")
        bad = ~np.isfinite(obs)
        if bad.any():
            env, agent, index = np.argwhere(bad)[0]
            raise ValueError(f"{self.name}: non-finite observation of {self.agents[agent]!r} "
                             f"(env {env}), field {self._fields[index]}")
        torques, present = self._observation_torques(obs)
        broken = ~np.isfinite(torques).all(axis=-1)
        if broken.any():   # e.g. diverged adaptive weights: never hand NaN to the env
            env, agent = np.argwhere(broken)[0]
            raise FloatingPointError(f"{self.name}: non-finite torque for "
                                     f"{self.agents[agent]!r} (env {env}); the controller's "
                                     f"internal state diverged")
        limit = self.spec.torque_limit
        torques = np.clip(torques, -limit, limit)
        if self.spec.action_mode == "torque":
            return torques
        return self._emit(torques, obs, present)

    def _observation_torques(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The law's torques (B, N, 2) [N m] on checked observations (B, N, D) float64, zero
        for absent followers, and the presence mask (B, N) (a compiled law may read the
        observations itself; by default :meth:`_torques` on the unpacked view)."""
        view = self.spec.layout.unpack(obs)
        # absent or failed followers of fixed-shape views observe all zeros: they get zero
        # torques (the env ignores them), and stateful laws keep their state frozen
        view["present"] = is_present(obs[..., self.spec.layout.heading])
        if self.obstacles is not None:
            view["obstacle_offsets"], view["obstacle_mask"] = self.obstacles(obs, view)
        return np.where(view["present"][..., None], self._torques(view), 0.0), view["present"]

    def _emit(self, torques: np.ndarray, obs: np.ndarray, present: np.ndarray) -> np.ndarray:
        """The velocity or residual action (B, N, 2) in [-1, 1] that the env turns into
        ``torques`` (module docstring); zero for absent followers (``present`` (B, N))."""
        spec = self.spec
        if spec.action_mode == "velocity":
            command = equivalent_velocity_command(torques, obs[..., spec.layout.body_velocity],
                                                  spec.velocity_gain, spec.robot)
            action = command / np.asarray(spec.velocity_limits)
        else:
            reference = self._residual_reference()
            if reference is None:
                return np.zeros_like(torques)
            action = (torques - reference.act_batch(obs)) / spec.residual_scale
        return np.where(present[..., None], np.clip(action, -1.0, 1.0), 0.0)

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal per-agent quantities of the last step, each (B, N) (none by default)."""
        return {}

    # ------------------------------------------------------------------ subclass hooks
    def _allocate(self, num_envs: int) -> None:
        """Allocate the (B, N, ...) state arrays (stateless policies keep nothing)."""

    def _reset_env(self, index: int, rng: np.random.Generator) -> None:
        """Start the episode of sub-environment ``index``."""

    def _torques(self, view: dict[str, np.ndarray]) -> np.ndarray:
        raise NotImplementedError
