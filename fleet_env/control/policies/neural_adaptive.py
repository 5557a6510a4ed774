"""C2 and C2-PD: reference model (outer loop) + NN adaptive tracking law (inner loop).

SPEC §6: each follower runs its own virtual holonomic agent (the reference model of §6.4)
and tracks it with the ν-space filtered-error NN law of §6.2-§6.3. Only the kinematic
parameters ``r_w``, ``R`` and ``d`` are known to the controller; the dynamics (``M_bar``,
``V_bar``, friction, disturbance) are left to the network. C2-PD is the same loop with
learning off (``W = 0``).

Per-agent state, shaped (B, N, ...): the virtual agent's leader-relative position and
velocity, and the weights ``W`` (N_h + 1, 2) and ``V`` (7, N_h). At the first step of an
episode the virtual agent starts where the robot is, with the robot's leader-relative
velocity; ``W(0) = 0`` and ``V(0) ~ U[-a, a]`` from the episode's seed.

Fleet tasks (issue 12, :mod:`~fleet_env.control.policies.targets`): the reference model's
centre term is the slot spring for a follower with an active slot (SPEC §3.4) and the polygon
spring on the observed r otherwise, and it feeds the slot's turn with the leader forward; a late
leader message is brought forward by its age. An absent or failed follower (all-zero observation)
keeps its state frozen, and its virtual agent restarts at the robot when it (re)appears. The
centralized ``"open"`` variant is refused on tasks with slots or followers that leave: it would
need every follower's slot and would not see a failed robot, which only the sensed
neighbours show.

Obstacles [BEYOND THESIS] (issue 13, :mod:`fleet_env.control.avoidance`): the FIRAS repulsion
adds to ``-grad U`` in the reference model, evaluated where the variant evaluates U (the
virtual point ``p_d`` for ``"hybrid"``/``"open"``, the obstacle points seen from ``p_d`` as
``(o - p) - e``; the robot for ``"closed"``), so the virtual agent goes round the obstacles and
the tracking loop follows it. The compiled pass has no repulsion: ``backend="auto"`` runs the
numpy law when avoidance is on, and ``"compiled"`` refuses it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fleet_env.control import (
    INPUT_SIZE,
    NeuralGains,
    ReferenceGains,
    apply_filter,
    bandwidth_ratio,
    check_bandwidth,
    local_potential_gradient,
    network_input,
    network_output,
    nominal_inertia,
    reference_acceleration,
    tracking_reference,
    tuning_rates,
    wheel_torques,
)
from fleet_env.control.avoidance import AvoidanceGains
from fleet_env.control.neural_compiled import (
    COMPILED_VARIANTS,
    DIAGNOSTICS,
    c2_coefficients,
    c2_step,
)
from fleet_env.control.policies.base import BatchedPolicy, EnvSpec
from fleet_env.control.policies.targets import LEADER_HORIZON, FollowerTarget, follower_target
from fleet_env.formation import potential_gradient

#: the implementations of the law: ``"auto"`` is ``"compiled"`` where it applies
BACKENDS = ("auto", "numpy", "compiled")


class NeuralAdaptivePolicy(BatchedPolicy):
    """NN adaptive formation controller (C2), or its PD baseline (C2-PD, ``learning=False``).

    The inner/outer bandwidth rule of SPEC §6.4 is checked at construction
    (:func:`fleet_env.control.check_bandwidth`) with the nominal ``M_bar`` as the design-time
    estimate; the law itself never uses ``M_bar``. ``enforce_bandwidth=False`` skips the
    check (for studies of the rule itself, e.g. ``benchmarks/reproduce_thesis.py``).
    ``leader_horizon`` and ``turn_feedforward`` are those of
    :func:`fleet_env.control.policies.targets.follower_target` (fleet tasks only).

    ``backend``: ``"numpy"`` runs the law as the numpy functions of
    :mod:`fleet_env.control` (the reference); ``"compiled"`` as the one-pass twin
    :func:`fleet_env.control.neural_compiled.c2_step` (the same numbers to ~1e-12, for the
    plain task: no slot block, no leader-link age, variant ``"hybrid"`` or ``"closed"``; other
    tasks raise); ``"auto"`` (default) picks ``"compiled"`` where it applies. ``obstacles``
    and ``avoidance`` add the obstacle repulsion (module docstring; numpy backend only).
    """

    def __init__(self, spec: EnvSpec, reference: ReferenceGains | None = None,
                 neural: NeuralGains | None = None, enforce_bandwidth: bool = True, *,
                 leader_horizon: float = LEADER_HORIZON, turn_feedforward: bool = True,
                 backend: str = "auto", obstacles: Any = None,
                 avoidance: AvoidanceGains | None = None) -> None:
        super().__init__(spec, obstacles=obstacles, avoidance=avoidance)
        self.reference = reference or ReferenceGains()
        self.neural = neural or NeuralGains()
        self.name = "nn_adaptive" if self.neural.learning else "nn_pd"
        self.decentralized = self.reference.variant != "open"
        if not self.decentralized and (spec.layout.slots or spec.agents_may_leave):
            raise ValueError("ReferenceGains.variant='open' (centralized) is not available "
                             "on tasks with slot formations or followers that fail or "
                             "arrive: it needs every follower's slot and does not sense "
                             "failed robots; use variant='hybrid' or 'closed'")
        self.leader_horizon = leader_horizon
        self.turn_feedforward = turn_feedforward
        inertia = nominal_inertia(spec.robot)
        # enforce_bandwidth=False only for studies of the rule itself (benchmarks)
        self.bandwidth_ratio = (check_bandwidth(self.reference, self.neural, inertia)
                                if enforce_bandwidth
                                else bandwidth_ratio(self.reference, self.neural, inertia))
        self._error_gain = np.asarray(self.neural.error_gain)
        self.backend = self._resolve_backend(backend)
        self._coefficients = (c2_coefficients(self.reference, self.neural, spec.robot,
                                              spec.control_dt, spec.radius, spec.side)
                              if self.backend == "compiled" else None)
        self._allocate(0)

    def _resolve_backend(self, backend: str) -> str:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        layout = self.spec.layout
        plain = (not layout.slots and not layout.link and self.obstacles is None
                 and self.reference.variant in COMPILED_VARIANTS)
        if backend == "compiled" and not plain:
            raise ValueError("backend='compiled' covers the plain task only (no slot "
                             "formation, a perfect leader link, no obstacle avoidance) with "
                             f"ReferenceGains.variant in {COMPILED_VARIANTS}; use "
                             "backend='numpy' or 'auto'")
        if backend == "auto":
            return "compiled" if plain else "numpy"
        return backend

    def law_settings(self) -> tuple:
        """Name, gains, ``leader_horizon``, ``turn_feedforward`` and the (resolved) backend
        (the two backends agree to ~1e-12, not bit for bit)."""
        return (self.name, self.reference, self.neural, self.leader_horizon,
                self.turn_feedforward, self.backend, *self.avoidance_settings())

    @property
    def potential_gains(self) -> tuple[float, float]:
        """``(K_c, K_a)`` of the reference model's potential U (SPEC §6.4)."""
        return self.reference.center_gain, self.reference.agent_gain

    def _allocate(self, num_envs: int) -> None:
        n, h = len(self.agents), self.neural.hidden_units
        self.reference_position = np.zeros((num_envs, n, 2))   # p_d - x_c_hat [m]
        self.reference_velocity = np.zeros((num_envs, n, 2))   # p_d_dot - x_c_hat_dot [m/s]
        self.W = np.zeros((num_envs, n, h + 1, 2))
        self.V = np.zeros((num_envs, n, INPUT_SIZE, h))
        self._started = np.zeros((num_envs, n), dtype=bool)   # per follower (arrivals)
        self._last: dict[str, np.ndarray] = {}
        self._diagnostics: np.ndarray | None = None   # (B, N, 2) of the compiled pass

    def _reset_env(self, index: int, rng: np.random.Generator) -> None:
        a = self.neural.initial_hidden_range
        self.W[index] = 0.0
        self.V[index] = rng.uniform(-a, a, size=self.V.shape[1:])
        self._started[index] = False

    def diagnostics(self) -> dict[str, np.ndarray]:
        """``tracking_error`` ||p_d - p|| [m], ``filtered_error`` ||r_nu||, and the weight
        norms ``output_weight_norm`` ||W||_F and ``hidden_weight_norm`` ||V||_F, each (B, N)."""
        if self._diagnostics is None:
            return dict(self._last)
        # compiled: the weight norms of the state (that of the last step unless an env was
        # reset since), which the step leaves out of its hot loop
        return {**{name: self._diagnostics[..., k].copy() for k, name in enumerate(DIAGNOSTICS)},
                **_weight_norms(self.W, self.V)}

    def _reference_gradient(self, view: dict[str, np.ndarray], target: FollowerTarget,
                            error: np.ndarray) -> np.ndarray:
        gains, spec = self.reference, self.spec
        kwargs = dict(radius=target.radius, side=spec.side, center_gain=gains.center_gain,
                      agent_gain=gains.agent_gain)
        if gains.variant == "open":   # every follower's virtual point (centralized, no slots)
            origin = np.zeros(error.shape[:1] + (2,))
            gradient = potential_gradient(self.reference_position, origin, **kwargs)
        elif gains.variant == "closed":
            gradient = local_potential_gradient(
                target.relative_position, view["neighbors"], view["neighbor_mask"], **kwargs,
                slot=target.slot, slot_active=target.slot_active)
        else:   # hybrid: own virtual point, neighbours' observed actual positions:
            # p_j - p_d_i = (p_j - p_i) - e_i
            offsets = view["neighbors"] - error[..., None, :]
            gradient = local_potential_gradient(
                self.reference_position, offsets, view["neighbor_mask"], **kwargs,
                slot=target.slot, slot_active=target.slot_active)
        # grad (U + U_rep) = grad U - F_rep, F_rep where the variant evaluates U
        return self._obstacle_force(view, gradient, None if gains.variant == "closed" else error)

    def _observation_torques(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._coefficients is None:
            return super()._observation_torques(obs)
        torques, present, self._diagnostics = c2_step(
            obs, self.spec.layout.n_neighbors, self._coefficients, self.reference_position,
            self.reference_velocity, self.W, self.V, self._started)
        return torques, present

    def _torques(self, view: dict[str, np.ndarray]) -> np.ndarray:
        """The law as the numpy functions of :mod:`fleet_env.control` (the reference)."""
        robot, neural, dt = self.spec.robot, self.neural, self.spec.control_dt
        d = robot.offset
        target = follower_target(view, self.spec.layout, self.spec.radius,
                                 horizon=self.leader_horizon,
                                 turn_feedforward=self.turn_feedforward)
        relative, theta, nu = target.relative_position, view["heading"], view["body_velocity"]
        leader_velocity, leader_acceleration = target.leader_velocity, target.leader_acceleration
        present = view["present"]
        self._started &= present   # an absent follower's virtual agent restarts on arrival
        fresh = ~self._started & present
        if fresh.any():   # the virtual agent starts at the robot
            self.reference_position[fresh] = relative[fresh]
            self.reference_velocity[fresh] = (apply_filter(theta, nu, d)
                                              - leader_velocity)[fresh]
            self._started[fresh] = True
        error = self.reference_position - relative                       # e = p_d - p
        gradient = self._reference_gradient(view, target, error)
        relative_acceleration = reference_acceleration(
            gradient, self.reference_velocity, leader_velocity, leader_acceleration,
            self.reference, target.slot_velocity, target.slot_acceleration)
        desired_velocity = self.reference_velocity + leader_velocity
        desired_acceleration = relative_acceleration + leader_acceleration
        nu_r, nu_r_dot, r_nu = tracking_reference(theta, nu, error, desired_velocity,
                                                  desired_acceleration, neural.error_slope, d)
        x = network_input(nu_r, nu_r_dot, nu)
        f_hat, z, sigma = network_output(self.W, self.V, x)
        torques = wheel_torques(f_hat + self._error_gain * r_nu, robot.wheel_radius,
                                robot.half_axle)
        # absent followers' states stay frozen (``live`` is 0 for them)
        live = present[..., None].astype(np.float64)
        if neural.learning:   # forward Euler at the control rate (SPEC §6.3), capped leakage
            W_dot, V_dot = tuning_rates(self.W, self.V, x, z, sigma, r_nu,
                                        output_rate=neural.output_rate,
                                        hidden_rate=neural.hidden_rate,
                                        e_modification=neural.e_modification, step=dt)
            self.W += (dt * live[..., None]) * W_dot
            self.V += (dt * live[..., None]) * V_dot
        # semi-implicit Euler of the reference model at the control rate (SPEC §6.4 allows ZOH)
        self.reference_velocity += (dt * live) * relative_acceleration
        self.reference_position += (dt * live) * self.reference_velocity
        self._last = {"tracking_error": np.linalg.norm(error, axis=-1),
                      "filtered_error": np.linalg.norm(r_nu, axis=-1),
                      **_weight_norms(self.W, self.V)}
        return torques


def _weight_norms(W: np.ndarray, V: np.ndarray) -> dict[str, np.ndarray]:
    """``||W||_F`` and ``||V||_F`` (B, N) of the weights (B, N, ..., ...)."""
    return {"output_weight_norm": np.linalg.norm(W, axis=(-2, -1)),
            "hidden_weight_norm": np.linalg.norm(V, axis=(-2, -1))}
