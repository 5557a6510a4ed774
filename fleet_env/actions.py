"""Action interfaces: what a policy's action means, config ``action_mode``
(docs/action_modes.md).

:class:`ActionMap` turns the actions of ``B`` envs x ``N`` followers (B, N, 2) into the wheel
torques the simulator applies, batched, with no loop over envs or agents:

* ``"torque"`` (default): the actions are the torques ``[tau_right, tau_left]`` [N m]
  (passed through unchanged: the simulator clips finite values to the torque limit and
  rejects NaN/inf naming the agent).
* ``"velocity"``: ``a`` in [-1, 1]^2 commands ``nu_cmd = a * velocity_limits`` =
  ``[v, omega]`` [m/s, rad/s]; the inner loop is feedback linearisation, SPEC §2 / thesis
  (4.5), with the *nominal* Table 3.1 model and a proportional velocity loop,
  ``tau = B_bar^-1 (M_bar K (nu_cmd - nu) + V_bar nu)`` (K = ``velocity_gain``,
  :func:`fleet_env.control.velocity_loop_torques`, precomputed in
  :class:`~fleet_env.control.velocity.VelocityLoop`), on each robot's measured body velocity
  ``nu`` (the simulator's state, which the observation also carries). The unknown plant's
  extra mass, friction and disturbance (SPEC §1.4) are not cancelled, so they still bite.
* ``"residual"``: ``tau = tau_ref + residual_scale * a`` with ``a`` in [-1, 1]^2 and
  ``tau_ref`` the torque of the reference controller ``residual_policy``
  (:mod:`fleet_env.control.policies`, default gains) acting on the observation the policy
  saw. The reference is stateful (C2's network and reference model): it is reset with each
  env's seed (a policy reset with the same seed is that controller bit for bit), and an env
  without a seed draws its reference seed from a generator seeded by the env's last seed.

In the normalised modes finite actions outside [-1, 1] are clipped to it (the torques are
then clipped to the torque limit, and counted, by the simulator); NaN/inf raise
``ValueError`` naming the env, the agent and the field before anything changes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.control.policies import BatchedPolicy, EnvSpec, make_policy
from fleet_env.control.policies.obstacles import reference_knowledge
from fleet_env.control.velocity import VelocityLoop
from fleet_env.sim import NonFiniteTorqueError

__all__ = ["ACTION_FIELDS", "ActionMap", "action_bounds"]

#: The two components of one follower's action in each mode.
ACTION_FIELDS = {"torque": ("tau_right", "tau_left"), "velocity": ("v", "omega"),
                 "residual": ("residual_right", "residual_left")}
# second word of the SeedSequence of a residual reference's seeds (its own stream)
_REFERENCE_STREAM = 15


def action_bounds(config: FleetConfig) -> tuple[np.ndarray, np.ndarray]:
    """One follower's action bounds ``(low, high)`` (2,) float32: ``+/- torque_limit`` [N m]
    in torque mode, ``+/- 1`` in the normalised modes."""
    limit = config.robot.torque_limit if config.action_mode == "torque" else 1.0
    high = np.full(2, limit, dtype=np.float32)
    return -high, high


class ActionMap:
    """Actions (B, N, 2) of ``num_envs`` envs to wheel torques (B, N, 2) [N m], per
    ``config.action_mode`` (module docstring).

    The residual mode needs the observation each env's policy acted on: :meth:`observe` is
    given every observation the envs return (the env adapters' :class:`EpisodeBatch` does
    it), and :meth:`reset_envs` every reset.
    """

    def __init__(self, config: FleetConfig, num_envs: int) -> None:
        self.config = config
        self.mode = config.action_mode
        self.num_envs = num_envs
        self.fields = ACTION_FIELDS[self.mode]
        self._velocity_loop = VelocityLoop(config.velocity_gain, config.robot,
                                           config.velocity_limits)
        self._observations: np.ndarray | None = None
        #: the torques (B, N, 2) [N m] of the last :meth:`torques` call (before the
        #: simulator's clipping), for recorders
        self.last_torques: np.ndarray | None = None
        self.reference: BatchedPolicy | None = None
        if self.mode == "residual":
            # it acts on observations: it knows the obstacles its follower senses, no map
            self.reference = make_policy(config.residual_policy,
                                         EnvSpec.from_env(config).for_torques(),
                                         obstacle_knowledge=reference_knowledge(config.world))
            self.reference.reset([None] * num_envs)
            self._seed_sources: list[np.random.Generator | None] = [None] * num_envs

    def reset_envs(self, envs: Sequence[int], seeds: Sequence[int | None] | None = None
                   ) -> None:
        """Envs ``envs`` start new episodes (``seeds[k]`` the seed of ``envs[k]``, or None)."""
        if self.reference is None:
            return
        drawn = []
        for k, b in enumerate(envs):
            seed = None if seeds is None else seeds[k]
            if seed is not None:
                self._seed_sources[b] = np.random.default_rng(
                    np.random.SeedSequence([int(seed), _REFERENCE_STREAM]))
                drawn.append(int(seed))
            else:
                source = self._seed_sources[b]
                if source is None:
                    source = self._seed_sources[b] = np.random.default_rng()
                drawn.append(int(source.integers(0, 2**63)))
        self.reference.reset_envs(list(envs), drawn)

    def observe(self, observations: np.ndarray) -> None:
        """The observations (B, N, D) the envs just returned (kept by reference: in-place
        refreshes of autoreset envs are seen)."""
        self._observations = observations

    def check(self, actions: np.ndarray, envs: np.ndarray | None = None) -> None:
        """Raise for a NaN/inf action of the envs where ``envs`` (B,) is True (all by
        default), naming the env, the agent and the field."""
        if envs is None and np.isfinite(actions).all():    # the usual case, one pass
            return
        bad = ~np.isfinite(actions)
        if envs is not None:
            bad &= envs[:, None, None]
        if not bad.any():
            return
        self._raise(actions, *(int(k) for k in np.argwhere(bad)[0]))

    def _raise(self, actions: np.ndarray, b: int, i: int, c: int) -> None:
        if self.mode == "torque":
            raise NonFiniteTorqueError(b, i, c, float(actions[b, i, c]))
        raise ValueError(f"action of 'follower_{i}' in env {b} has non-finite "
                         f"{self.fields[c]}: {actions[b, i, c]}")

    def torques(self, actions: np.ndarray, body_velocity: np.ndarray,
                advance: np.ndarray | None = None) -> np.ndarray:
        """Wheel torques (B, N, 2) [N m] for ``actions`` (B, N, 2) float64, given the robots'
        body velocities ``nu`` (B, N, 2) [m/s, rad/s]; envs where ``advance`` (B,) is False
        are not stepped (their actions are ignored and the reference's state stays)."""
        self.last_torques = self._torques(actions, body_velocity, advance)
        return self.last_torques

    def _torques(self, actions: np.ndarray, body_velocity: np.ndarray,
                 advance: np.ndarray | None) -> np.ndarray:
        if self.mode == "torque":
            return actions
        if self.mode == "velocity":   # check, clip and law in one compiled pass
            torques, bad = self._velocity_loop(actions, body_velocity, advance)
            if bad is not None:
                self._raise(actions, *bad)
            return torques
        self.check(actions, advance)
        if advance is not None:
            actions = np.where(advance[:, None, None], actions, 0.0)
        a = np.clip(actions, -1.0, 1.0)
        if self._observations is None:
            raise RuntimeError("the residual action mode needs the envs' observations: "
                               "reset before stepping")
        observations = self._observations
        if advance is not None:   # all-zero observations: absent, the law's state is frozen
            observations = np.where(advance[:, None, None], observations, 0.0)
        # through float32, the torque action space's dtype, as a torque-mode policy's
        # torques reach the env: a zero residual is then that policy's run bit for bit
        reference = self.reference.act_batch(observations).astype(np.float32)
        return reference.astype(np.float64) + self.config.residual_scale * a
