"""Reference policies by name: ``make_policy(name, env, **overrides)``."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from fleet_env.config import REFERENCE_POLICIES
from fleet_env.control import FormationGains, NeuralGains, ReferenceGains
from fleet_env.control.avoidance import AvoidanceGains
from fleet_env.control.policies.base import BatchedPolicy, EnvSpec
from fleet_env.control.policies.neural_adaptive import NeuralAdaptivePolicy
from fleet_env.control.policies.obstacles import (
    KNOWLEDGE,
    MapObstacles,
    SensorObstacles,
    default_knowledge,
    map_provider,
)
from fleet_env.control.policies.potential_field import PotentialFieldPolicy
from fleet_env.validation import check_choice

POLICIES = REFERENCE_POLICIES

#: The thesis's names of the controllers, for tables and figures.
LABELS = {"pf_fbl": "C1", "pf_fbl_ff": "C1-FF", "nn_adaptive": "C2", "nn_pd": "C2-PD"}

DESCRIPTIONS = {
    "pf_fbl": "C1: potential field (4.79) + feedback linearisation, nominal model",
    "pf_fbl_ff": "C1-FF: C1 with the leader-velocity feedforward of SPEC §4.3",
    "nn_adaptive": "C2: reference model (SPEC §6.4) + NN adaptive tracking (SPEC §6.3)",
    "nn_pd": "C2-PD: C2 with learning off (W = 0)",
}

# the name fixes these fields; overriding them would make the name lie
_FIXED = {"pf_fbl": {"feedforward": False}, "pf_fbl_ff": {"feedforward": True},
          "nn_adaptive": {"learning": True}, "nn_pd": {"learning": False}}


def _split(overrides: dict[str, Any], *gain_types: type) -> list[dict[str, Any]]:
    parts: list[dict[str, Any]] = [{} for _ in gain_types]
    names = [{f.name for f in fields(t)} for t in gain_types]
    for key, value in overrides.items():
        owner = next((i for i, n in enumerate(names) if key in n), None)
        if owner is None:
            valid = sorted(set().union(*names))
            raise TypeError(f"unknown override {key!r}; valid overrides: {valid}")
        parts[owner][key] = tuple(value) if isinstance(value, list) else value
    return parts


def make_policy(name: str, env: Any, *, backend: str = "auto",
                obstacle_knowledge: str | None = None, **overrides: Any) -> BatchedPolicy:
    """A reference policy for ``env`` (a fleet env, a :class:`~fleet_env.config.FleetConfig`
    or an :class:`~fleet_env.control.policies.base.EnvSpec`).

    The policy reads the control period, torque limit, r, L, the observation layout and the
    nominal robot parameters from the env's configuration, never the simulator's state.
    ``overrides`` are fields of the controller's gain dataclasses
    (:class:`~fleet_env.control.FormationGains` for ``pf_*``;
    :class:`~fleet_env.control.ReferenceGains` and :class:`~fleet_env.control.NeuralGains`
    for ``nn_*``). ``backend`` is that of
    :class:`~fleet_env.control.policies.neural_adaptive.NeuralAdaptivePolicy` for ``nn_*``
    (``"auto"``, ``"numpy"`` or ``"compiled"``); the ``pf_*`` laws are numpy only. Call
    ``reset(seed)`` before acting.

    Obstacles (issue 13, docs/obstacles.md "Avoidance"): ``obstacle_knowledge`` is where the
    law's FIRAS repulsion learns the obstacles: ``"map"`` (the env's true map through its
    ``known_obstacles()``; the default when the config has obstacles, and it needs the env
    itself, not a config), ``"sensor"`` (the follower's own sensor block; needs
    ``follower_sensor != "none"``) or ``"none"`` (the default without obstacles: exactly the
    empty world's law). The repulsion's gains are overrides too (the fields of
    :class:`~fleet_env.control.avoidance.AvoidanceGains`: ``repulsion_gain``,
    ``influence_distance``, ``max_repulsion``). With avoidance on, ``backend="auto"`` runs the
    ``nn_*`` laws in numpy (the compiled pass has no repulsion).
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; available: {list(POLICIES)}")
    fixed = _FIXED[name]
    clash = sorted(set(overrides) & set(fixed))
    if clash:
        raise TypeError(f"{name!r} fixes {clash}; choose the policy name instead")
    spec = EnvSpec.from_env(env)
    knowledge = (default_knowledge(spec.world) if obstacle_knowledge is None
                 else check_choice("obstacle_knowledge", obstacle_knowledge, KNOWLEDGE))
    if name.startswith("pf_"):
        if backend not in ("auto", "numpy"):
            raise ValueError(f"{name!r} has the numpy backend only, got backend={backend!r}")
        gains, avoidance = _split(overrides, FormationGains, AvoidanceGains)
        return PotentialFieldPolicy(spec, FormationGains(**gains, **fixed),
                                    **_avoidance(knowledge, env, spec, avoidance))
    reference, neural, avoidance = _split(overrides, ReferenceGains, NeuralGains,
                                          AvoidanceGains)
    return NeuralAdaptivePolicy(spec, ReferenceGains(**reference),
                                replace(NeuralGains(**neural), **fixed), backend=backend,
                                **_avoidance(knowledge, env, spec, avoidance))


def _avoidance(knowledge: str, env: Any, spec: EnvSpec, gains: dict[str, Any]
               ) -> dict[str, Any]:
    """The ``obstacles``/``avoidance`` keywords of a policy for ``obstacle_knowledge``."""
    if knowledge == "none":
        if gains:
            raise TypeError(f"the avoidance overrides {sorted(gains)} need "
                            f"obstacle_knowledge='map' or 'sensor', not 'none'")
        return {}
    if knowledge == "sensor":
        if spec.world.follower_sensor == "none":
            raise ValueError("invalid obstacle_knowledge: 'sensor' needs a follower sensor "
                             "(follower_sensor='lidar' or 'nearest'), got "
                             "follower_sensor='none'")
        source: Any = SensorObstacles(spec.layout, spec.world)
    else:
        source = MapObstacles(map_provider(env))
    return {"obstacles": source, "avoidance": AvoidanceGains(**gains)}
