"""The reference controllers on the fleet tasks of issue 12, from synthetic observations.

The env side (slot formations, failures, the late leader link) is tested end to end elsewhere;
here the observation contract of :class:`fleet_env.tasks.ObservationLayout` with its slot block
and message age is fed to the control math and the four policies directly.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import baselines
import fleet_env
from baselines.policies.features import FeatureMap, to_body_frame
from baselines.policies.neural_adaptive import NeuralAdaptivePolicy
from baselines.policies.potential_field import PotentialFieldPolicy
from baselines.policies.protocol import EnvSpec, _field_names
from fleet_env.control import (FormationGains, NeuralGains, ReferenceGains, extrapolate_leader,
                               leader_turn_rate, local_potential_gradient, observed_radius,
                               slot_motion)
from fleet_env.tasks import ObservationLayout

#: torques of the four policies on stored default-layout observations, computed with the code
#: before issue 12 (commit 1a9ffec): today's configs must keep exactly these numbers
EXPECTED = Path(__file__).parent / "data" / "fleet_controllers_default_torques.npz"
K = 3                   # neighbour slots of the synthetic layouts
KC, KA, L = 10.0, 30.0, 1.5


def fleet_spec(n: int = 4, slots: bool = True, link: bool = True, **changes) -> EnvSpec:
    spec = EnvSpec.from_env(fleet_env.make_config(n_followers=n, n_neighbors=K))
    return replace(spec, layout=ObservationLayout(K, slots=slots, link=link), **changes)


def policies(spec: EnvSpec) -> dict[str, baselines.BatchedPolicy]:
    return {"pf_fbl": PotentialFieldPolicy(spec, FormationGains()),
            "pf_fbl_ff": PotentialFieldPolicy(spec, FormationGains(feedforward=True)),
            "nn_adaptive": NeuralAdaptivePolicy(spec),
            "nn_pd": NeuralAdaptivePolicy(spec, neural=NeuralGains(learning=False))}


def observation(layout: ObservationLayout, *, relative=(0.0, 0.0), theta=0.0, nu=(0.0, 0.0),
                leader_velocity=(0.0, 0.0), leader_acceleration=(0.0, 0.0), neighbors=(),
                radius=1.0, slot=None, age=0.0) -> np.ndarray:
    """One follower's observation (float64) of ``layout``, field by field."""
    obs = np.zeros(layout.size)
    obs[layout.relative_position] = relative
    obs[layout.heading] = np.cos(theta), np.sin(theta)
    obs[layout.body_velocity] = nu
    obs[layout.leader_velocity] = leader_velocity
    obs[layout.leader_acceleration] = leader_acceleration
    for k, offset in enumerate(neighbors):
        obs[layout.neighbors.start + 2 * k:layout.neighbors.start + 2 * k + 2] = offset
        obs[layout.neighbor_mask.start + k] = 1.0
    obs[layout.circumradius] = radius
    obs[layout.side_index] = L
    if layout.slots and slot is not None:
        obs[layout.slot] = (1.0, *slot)
    if layout.link:
        obs[layout.broadcast_age] = age
    return obs


# ------------------------------------------------------------------ the gradient
def test_slot_spring_replaces_the_centre_term_where_active(rng):
    p = rng.uniform(-2, 2, (6, 2))
    slot = rng.uniform(-2, 2, (6, 2))
    offsets = rng.uniform(-1.2, 1.2, (6, K, 2))
    mask = rng.random((6, K)) < 0.7
    active = np.array([True, False, True, False, True, False])
    radius = rng.uniform(0.8, 1.3, 6)
    got = local_potential_gradient(p, offsets, mask, radius=radius, side=L, center_gain=KC,
                                   agent_gain=KA, slot=slot, slot_active=active)
    for i in range(6):   # naive, per follower and neighbour (SPEC §3.1, §3.4)
        if active[i]:
            want = KC * (p[i] - slot[i])
        else:
            d = np.linalg.norm(p[i])
            want = KC * (d - radius[i]) * p[i] / d
        for k in range(K):
            d = np.linalg.norm(offsets[i, k])
            if mask[i, k] and d < L:
                want = want + KA * (d - L) * (-offsets[i, k]) / d
        np.testing.assert_allclose(got[i], want, rtol=1e-12, atol=1e-12)


def test_slot_spring_is_the_gradient_of_its_potential(rng):
    p, slot = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
    energy = lambda q: 0.5 * KC * np.sum((q - slot) ** 2)   # noqa: E731
    grad = local_potential_gradient(p, np.zeros((K, 2)), np.zeros(K, dtype=bool), radius=1.0,
                                    side=L, center_gain=KC, agent_gain=KA, slot=slot,
                                    slot_active=np.array(True))
    h = 1e-6
    numeric = [(energy(p + h * e) - energy(p - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(grad, numeric, atol=1e-6)


def test_slot_needs_its_flag():
    with pytest.raises(ValueError, match="slot_active"):
        local_potential_gradient(np.ones(2), np.zeros((K, 2)), np.zeros(K, dtype=bool),
                                 radius=1.0, side=L, center_gain=KC, agent_gain=KA,
                                 slot=np.zeros(2))


def test_observed_radius_is_exact_for_a_fixed_fleet():
    r = fleet_env.make_config(n_followers=5).circumradius
    assert observed_radius(np.float64(np.float32(r)), r) == r     # float32 round trip -> r
    assert observed_radius(np.float64(1.2), r) == 1.2            # a changed fleet: as observed


# ------------------------------------------------------------------ the leader link
def test_extrapolation_is_exact_for_constant_acceleration(rng):
    x0, v0, a = rng.normal(size=(3, 5, 2))
    age = rng.uniform(0, 3, 5)
    p = rng.normal(size=(5, 2))
    x_now = x0 + v0 * age[:, None] + 0.5 * a * age[:, None] ** 2
    relative, velocity = extrapolate_leader(p - x0, v0, a, age)
    np.testing.assert_allclose(relative, p - x_now, atol=1e-12)
    np.testing.assert_allclose(velocity, v0 + a * age[:, None], atol=1e-12)
    same, v_same = extrapolate_leader(p - x0, v0, a, 0.0)
    np.testing.assert_array_equal(same, p - x0)
    np.testing.assert_array_equal(v_same, v0)


def test_extrapolation_holds_the_acceleration_for_the_horizon_only():
    v, a, p = np.array([1.0, 0.0]), np.array([0.0, 2.0]), np.zeros(2)
    relative, velocity = extrapolate_leader(p, v, a, 3.0, horizon=1.0)
    # 1 s at 2 m/s^2 (+1 m, then 2 m/s), then 2 s at (1, 2) m/s: y = 1 + 4
    np.testing.assert_allclose(-relative, [3.0, 5.0])
    np.testing.assert_allclose(velocity, [1.0, 2.0])


def test_turn_rate_and_slot_motion_of_a_circling_leader():
    speed, radius, t = 0.3, 2.0, 0.7
    omega = speed / radius
    psi = omega * t
    v = speed * np.array([-np.sin(psi), np.cos(psi)])
    a = -speed * omega * np.array([np.cos(psi), np.sin(psi)])
    assert leader_turn_rate(v, a) == pytest.approx(omega)
    assert leader_turn_rate(np.zeros(2), a) == 0.0
    offset = np.array([-1.0, 0.5])
    rot = lambda ang: np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])  # noqa: E731
    s = lambda tt: rot(omega * tt) @ offset   # noqa: E731
    h = 1e-4
    velocity, acceleration = slot_motion(s(t), np.asarray(omega))
    np.testing.assert_allclose(velocity, (s(t + h) - s(t - h)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(acceleration, (s(t + h) - 2 * s(t) + s(t - h)) / h**2, atol=1e-5)


def test_a_late_message_acts_like_the_fresh_one():
    """Same torques from a message of age 0.4 s as from the leader's state now."""
    spec = fleet_spec(slots=False)
    lay = spec.layout
    x_msg, v_msg, a_c, age = np.array([1.0, 2.0]), np.array([0.1, 0.05]), np.array([0.02, -0.01]), 0.4
    x_now, v_now = x_msg + v_msg * age + 0.5 * a_c * age**2, v_msg + a_c * age
    p = np.array([1.8, 2.5])
    late = observation(lay, relative=p - x_msg, theta=0.3, nu=(0.1, 0.02),
                       leader_velocity=v_msg, leader_acceleration=a_c, radius=spec.radius,
                       age=age)
    fresh = observation(lay, relative=p - x_now, theta=0.3, nu=(0.1, 0.02),
                        leader_velocity=v_now, leader_acceleration=a_c, radius=spec.radius)
    ignored = np.where(np.arange(lay.size) == lay.broadcast_age, 0.0, late)

    def run(policy, obs):   # a few steps: the NN's virtual agent starts at the robot
        policy.reset(0)
        return [policy.act_batch(np.tile(obs, (1, 4, 1))) for _ in range(5)][-1]

    for name, policy in policies(spec).items():
        want = run(policy, fresh)
        np.testing.assert_allclose(run(policy, late), want, atol=1e-12, err_msg=name)
        assert not np.allclose(run(policy, ignored), want), name   # the age is really used


# ------------------------------------------------------------------ the policies
def test_a_follower_at_its_slot_with_a_static_leader_gets_no_torque():
    spec = fleet_spec()
    lay = spec.layout
    at_slot = observation(lay, relative=(0.4, -1.1), slot=(0.4, -1.1), radius=spec.radius,
                          theta=0.7)
    off_slot = observation(lay, relative=(0.9, -1.1), slot=(0.4, -1.1), radius=spec.radius,
                           theta=0.7)
    on_ring = observation(lay, relative=(0.0, spec.radius), radius=spec.radius)
    for name, policy in policies(spec).items():
        policy.reset(0)
        torques = policy.act_batch(np.stack([at_slot, off_slot, on_ring, at_slot])[None])[0]
        np.testing.assert_allclose(torques[[0, 2, 3]], 0.0, atol=1e-12, err_msg=name)
        if name.startswith("pf"):   # the NN's virtual agent starts at the robot
            assert np.abs(torques[1]).max() > 0.1, name


def test_slot_turn_feedforward_moves_with_the_slot():
    """C1-FF at a slot of a turning leader: the feedforward is the slot's velocity, so the
    torque differs from the leader-velocity-only law (and equals it without the turn)."""
    spec = fleet_spec(link=False)
    lay = spec.layout
    speed, omega = 0.1, 0.1
    obs = observation(lay, relative=(0.0, -3.0), slot=(0.0, -3.0), radius=spec.radius,
                      leader_velocity=(speed, 0.0), leader_acceleration=(0.0, speed * omega),
                      nu=(speed, 0.0))
    batch = np.tile(obs, (1, 4, 1))
    turning = PotentialFieldPolicy(spec, FormationGains(feedforward=True))
    plain = PotentialFieldPolicy(spec, FormationGains(feedforward=True), turn_feedforward=False)
    turning.reset(0)
    plain.reset(0)
    assert not np.allclose(turning.act_batch(batch), plain.act_batch(batch))
    straight = observation(lay, relative=(0.0, -3.0), slot=(0.0, -3.0), radius=spec.radius,
                           leader_velocity=(speed, 0.0), nu=(speed, 0.0))
    batch = np.tile(straight, (1, 4, 1))
    np.testing.assert_array_equal(turning.act_batch(batch), plain.act_batch(batch))


@pytest.mark.parametrize("slots,link", [(True, True), (False, False), (True, False)])
def test_zero_observations_give_finite_zero_torques(slots, link):
    spec = fleet_spec(slots=slots, link=link)
    lay = spec.layout
    live = observation(lay, relative=(1.0, 0.5), theta=0.2, nu=(0.1, 0.0), radius=spec.radius,
                       slot=(0.5, 0.5), neighbors=[(0.3, 0.2)])
    for name, policy in policies(spec).items():
        policy.reset([0, 1])
        obs = np.zeros((2, 4, lay.size))
        obs[1, :2] = live
        for _ in range(20):
            torques = policy.act_batch(obs)
            assert np.isfinite(torques).all(), name
            np.testing.assert_array_equal(torques[0], 0.0)
            np.testing.assert_array_equal(torques[1, 2:], 0.0)
        # the absent followers do not change the live ones' torques
        solo = policies(spec)[name]
        solo.reset([0, 1])
        alone = np.zeros_like(obs)
        alone[1, :2] = live
        for _ in range(20):
            want = solo.act_batch(alone)
        np.testing.assert_array_equal(torques, want)


def test_an_arriving_follower_starts_its_virtual_agent_where_it_is():
    spec = fleet_spec(slots=False, link=False)
    lay = spec.layout
    policy = NeuralAdaptivePolicy(spec)
    policy.reset(0)
    obs = np.zeros((1, 4, lay.size))
    policy.act_batch(obs)                 # everyone absent
    obs[0, 1] = observation(lay, relative=(2.0, 1.0), radius=spec.radius)
    policy.act_batch(obs)
    assert policy.reference_position[0, 1] == pytest.approx([2.0, 1.0], abs=1e-2)
    np.testing.assert_array_equal(policy.reference_position[0, [0, 2, 3]], 0.0)


def test_default_layout_keeps_todays_torques():
    stored = np.load(EXPECTED)
    config = fleet_env.make_config(n_followers=4)
    for name in baselines.POLICIES:
        policy = baselines.make_policy(name, config)
        policy.reset([5, 6])
        got = np.stack([policy.act_batch(obs) for obs in stored["observations"]])
        # to the last bits of a float64 sum: BLAS/numpy builds differ by ~1e-16 (numpy 2.4.6
        # changed C1's torques by 6e-16), which is not a change of the controllers' law.
        # C2's torques were re-pinned for its capped e-modification leakage (issue 13): these
        # synthetic observations have ||r_nu|| beyond the cap; with the cap removed the old
        # values are reproduced to 1e-12.
        np.testing.assert_allclose(got, stored[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_open_variant_is_refused_on_slot_tasks():
    with pytest.raises(ValueError, match="variant='open'"):
        NeuralAdaptivePolicy(fleet_spec(link=False), ReferenceGains(variant="open"))
    with pytest.raises(ValueError, match="variant='open'"):
        NeuralAdaptivePolicy(fleet_spec(slots=False, agents_may_leave=True),
                             ReferenceGains(variant="open"))
    NeuralAdaptivePolicy(fleet_spec(slots=False), ReferenceGains(variant="open"))  # link only


def test_agents_that_left_are_not_acted_for():
    lay = ObservationLayout(K)
    obs = {f"follower_{i}": observation(lay, relative=(1.0 + i, 0.0)).astype(np.float32)
           for i in range(4)}
    del obs["follower_2"]
    fixed = PotentialFieldPolicy(fleet_spec(slots=False, link=False))
    fixed.reset(0)
    with pytest.raises(ValueError, match="missing.*follower_2"):
        fixed.act(obs)
    leaving = PotentialFieldPolicy(fleet_spec(slots=False, link=False, agents_may_leave=True))
    leaving.reset(0)
    actions = leaving.act(obs)
    assert sorted(actions) == ["follower_0", "follower_1", "follower_3"]


# ------------------------------------------------------------------ features
@pytest.mark.parametrize("slots,link", [(False, False), (True, False), (False, True),
                                        (True, True)])
def test_field_names_cover_the_layout(slots, link):
    lay = ObservationLayout(K, slots=slots, link=link)
    names = _field_names(lay)
    assert len(names) == lay.size
    if slots:
        assert names[lay.slot.start:lay.slot.stop] == ["slot.active", "slot.x", "slot.y"]
    if link:
        assert names[lay.broadcast_age] == "broadcast_age"


def test_body_frame_rotates_the_slot():
    lay = ObservationLayout(K, slots=True, link=True)
    theta = 0.9
    obs = observation(lay, theta=theta, slot=(1.0, 0.0), age=0.3)
    body = to_body_frame(obs, lay)
    np.testing.assert_allclose(body[lay.slot], [1.0, np.cos(theta), -np.sin(theta)], atol=1e-6)
    assert body[lay.broadcast_age] == pytest.approx(0.3)
    np.testing.assert_allclose(FeatureMap("body", lay)(np.tile(obs, 2)), np.tile(body, 2))
