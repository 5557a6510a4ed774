"""The reference controllers' obstacle repulsion (issue 13, docs/obstacles.md "Avoidance"):
Khatib's FIRAS force, the lidar's one point per obstacle, a follower going round a disc, the
empty-world law unchanged, and ``make_policy``'s ``obstacle_knowledge``."""


import numpy as np
import pytest

import fleet_env
from fleet_env.config import RobotParams, make_config
from fleet_env.control import (
    FormationGains,
    formation_acceleration,
    linearizing_torques,
    local_potential_gradient,
    nominal_inertia,
)
from fleet_env.control.avoidance import (
    AvoidanceGains,
    lidar_points,
    point_forces,
    repulsion_force,
    repulsion_potential,
)
from fleet_env.control.policies import make_policy
from fleet_env.control.policies.base import EnvSpec
from fleet_env.control.policies.neural_adaptive import NeuralAdaptivePolicy
from fleet_env.control.policies.obstacles import (
    MapObstacles,
    SensorObstacles,
    sensed_obstacle_points,
)
from fleet_env.control.policies.potential_field import PotentialFieldPolicy
from fleet_env.dynamics import PlantParams, rk4_step
from fleet_env.tasks import ObservationLayout
from fleet_env.world import ObstacleWorld

GAINS = AvoidanceGains()
BODY = 0.25


def disc_offset(p, disc):
    """``o - p`` (..., 2) to the nearest surface point of the disc ``[x, y, radius]``."""
    delta = disc[:2] - p
    dist = np.linalg.norm(delta, axis=-1, keepdims=True)
    return delta * (dist - disc[2]) / dist


def disc_scan(p, heading, disc, beams, max_range):
    """Normalised lidar ranges (beams,) of one disc seen from ``p`` (ray-circle hits)."""
    angle = heading + 2.0 * np.pi * np.arange(beams) / beams
    u = np.stack((np.cos(angle), np.sin(angle)), -1)
    c = disc[:2] - p
    along = u @ c
    gap = along**2 - (c @ c - disc[2] ** 2)
    hit = (gap >= 0) & (along > 0)
    distance = np.where(hit, along - np.sqrt(np.maximum(gap, 0.0)), np.inf)
    return np.minimum(distance / max_range, 1.0)


# ------------------------------------------------------------------ the FIRAS force
@pytest.mark.parametrize("clearance", [0.05, 0.11, 0.2, 0.35, 0.49])
def test_force_is_the_negative_gradient_of_the_potential(clearance):
    disc = np.array([0.3, -0.2, 0.4])
    direction = np.array([np.cos(2.0), np.sin(2.0)])
    p = disc[:2] + (disc[2] + BODY + clearance) * direction

    def potential(q):
        offset = disc_offset(q, disc)
        return float(repulsion_potential(np.linalg.norm(offset) - BODY, GAINS))

    h = 1e-6
    gradient = np.array([(potential(p + h * e) - potential(p - h * e)) / (2 * h)
                         for e in np.eye(2)])
    force = repulsion_force(disc_offset(p, disc)[None], np.array([True]), BODY, GAINS)
    np.testing.assert_allclose(force, -gradient, rtol=1e-5, atol=1e-7)
    assert force @ direction > 0.0            # away from the obstacle
    np.testing.assert_allclose(force @ np.array([-direction[1], direction[0]]), 0.0,
                               atol=1e-12)   # along the normal


def test_force_vanishes_beyond_the_influence_distance_and_is_capped():
    rho0 = GAINS.influence_distance
    clearances = np.array([-0.1, 0.0, 1e-4, 0.05, GAINS.cap_distance, 0.3, rho0 - 1e-6, rho0,
                           rho0 + 0.1, 2.0])
    offsets = np.stack((clearances + BODY, np.zeros_like(clearances)), -1)[:, None]
    forces = point_forces(offsets, np.ones((len(clearances), 1), bool), BODY, GAINS)[:, 0]
    magnitude = np.linalg.norm(forces, axis=-1)
    assert np.all(magnitude <= GAINS.max_repulsion + 1e-9)
    np.testing.assert_allclose(magnitude[:5], GAINS.max_repulsion)   # capped, incl. contact
    assert np.all(magnitude[5:7] > 0) and np.all(magnitude[7:] == 0.0)
    assert np.all(forces[:7, 0] < 0)   # the obstacle is at +x: pushed towards -x
    assert np.all(np.diff(magnitude[4:]) <= 0)
    masked = point_forces(offsets, np.zeros((len(clearances), 1), bool), BODY, GAINS)
    assert np.all(masked == 0.0)
    # the potential is continuous at the cap and its slope there is -max_repulsion
    rho_c, h = GAINS.cap_distance, 1e-6
    u = repulsion_potential(np.array([rho_c - h, rho_c, rho_c + h]), GAINS)
    np.testing.assert_allclose(np.diff(u) / h, -GAINS.max_repulsion, rtol=1e-4)


def test_gains_are_validated_naming_the_field():
    for name in ("repulsion_gain", "influence_distance", "max_repulsion"):
        for bad in (0.0, -1.0, float("nan")):
            with pytest.raises(ValueError, match=f"AvoidanceGains.{name}"):
                AvoidanceGains(**{name: bad})
    gains = AvoidanceGains(repulsion_gain=0.3, influence_distance=0.8, max_repulsion=20.0)
    rho = gains.cap_distance
    f = gains.repulsion_gain * (1 / rho - 1 / gains.influence_distance) / rho**2
    assert 0 < rho < gains.influence_distance and f == pytest.approx(20.0)


# ------------------------------------------------------------------ the lidar
def test_lidar_points_turn_beams_into_world_offsets():
    ranges = np.ones(8)
    ranges[0], ranges[2] = 0.2, 0.5           # ahead, and to the left
    offsets, mask = lidar_points(ranges, np.array(np.pi / 2), 3.0)
    np.testing.assert_allclose(offsets[0], [0.0, 0.6], atol=1e-12)    # heading +y
    np.testing.assert_allclose(offsets[2], [-1.5, 0.0], atol=1e-12)
    assert mask.tolist() == [True, False, True] + [False] * 5
    plateau = lidar_points(np.array([1.0, 0.4, 0.4, 0.4, 1.0]), np.array(0.0), 1.0)[1]
    assert plateau.tolist() == [False, False, False, True, False]   # one point per plateau


def test_lidar_weighting_does_not_grow_with_the_beam_count():
    p, heading = np.array([0.0, 0.0]), 0.3
    disc = np.array([0.5, 0.35, 0.3])          # clearance 0.31 m: inside rho_0
    truth = np.linalg.norm(repulsion_force(disc_offset(p, disc)[None], np.array([True]),
                                           BODY, GAINS))
    totals, naive = [], []
    for beams in (16, 64, 256, 1024):
        ranges = disc_scan(p, heading, disc, beams, 3.0)
        offsets, mask = lidar_points(ranges, np.array(heading), 3.0)
        assert mask.sum() == 1
        totals.append(np.linalg.norm(repulsion_force(offsets, mask, BODY, GAINS)))
        naive.append(np.linalg.norm(repulsion_force(offsets, ranges < 1.0, BODY, GAINS)))
    np.testing.assert_allclose(totals, truth, rtol=0.1)
    assert naive[-1] > 20 * naive[0]          # every beam's point would scale with beams


# ------------------------------------------------------------------ one follower, one disc
def _single_follower(disc, avoid, sensor=None, steps=7000):
    """C1-FF drives one follower behind a goal moving at the 0.1 m/s cruise past a disc
    (known from the map, or the ``sensor`` "nearest" or "lidar" (64 beams) block); returns
    the clearances and the final position."""
    robot, b = RobotParams(), BODY
    world = ObstacleWorld(follower_sensor=sensor or "none", nearest_obstacles=1,
                          lidar_beams=64)
    layout = ObservationLayout(0, radius=0.01, sensor=sensor or "none", lidar_beams=64,
                               lidar_range=world.lidar_range, nearest_obstacles=1)
    spec = EnvSpec(agents=("f0",), control_dt=0.01, torque_limit=5.0, radius=0.01, side=1.5,
                   layout=layout, robot=robot, world=world, body_radius=b)
    state = np.zeros((1, 1, 5))

    def known():
        offset = disc_offset(state[0, 0, :2], disc)
        return offset[None, None, None], np.array([[[np.linalg.norm(offset) < 1.5]]])

    source = (SensorObstacles(layout, world) if sensor else MapObstacles(known)) if avoid \
        else None
    policy = PotentialFieldPolicy(spec, FormationGains(feedforward=True), obstacles=source)
    policy.reset(0)
    plant = PlantParams.nominal(make_config(), (1, 1))
    clearance = np.empty(steps)
    for step in range(steps):
        t = step * 0.01
        goal = np.array([0.1 * min(t, 45.0) - 0.5, 0.0])
        x = state[0, 0]
        obs = np.zeros(layout.size)
        obs[:6] = [*(x[:2] - goal), np.cos(x[2]), np.sin(x[2]), *x[3:5]]
        obs[6] = 0.1 * (t < 45.0)
        obs[10:12] = 0.01, 1.5
        if sensor == "nearest":
            offsets, mask = known()
            obs[12:] = [*offsets[0, 0, 0], float(mask[0, 0, 0])]
        elif sensor == "lidar":
            obs[12:] = disc_scan(x[:2], x[2], disc, 64, world.lidar_range)
        tau = policy.act_batch(obs[None, None])
        forces = np.stack(((tau[..., 0] + tau[..., 1]) / robot.wheel_radius,
                           robot.half_axle * (tau[..., 0] - tau[..., 1]) / robot.wheel_radius),
                          -1)
        state = rk4_step(state, forces, t, 0.01, plant)
        clearance[step] = np.linalg.norm(state[0, 0, :2] - disc[:2]) - disc[2] - b
    return clearance, state[0, 0, :2]


@pytest.mark.parametrize("lateral", [0.1, -0.3])
def test_a_follower_goes_round_a_disc_and_reaches_the_goal_side(lateral):
    disc = np.array([2.0, lateral, 0.4])
    blind, _ = _single_follower(disc, avoid=False, steps=3000)
    assert blind.min() < 0.0                   # without avoidance it drives into the disc
    clearance, final = _single_follower(disc, avoid=True)
    assert clearance.min() > 0.1
    np.testing.assert_allclose(final, [4.0, 0.0], atol=0.05)   # past the disc, at the goal


def test_a_follower_with_a_lidar_goes_round_a_disc():
    clearance, final = _single_follower(np.array([2.0, 0.1, 0.4]), avoid=True, sensor="lidar")
    assert clearance.min() > 0.1
    np.testing.assert_allclose(final, [4.0, 0.0], atol=0.05)


def test_the_nearest_sensor_block_gives_the_map_law():
    disc = np.array([2.0, 0.1, 0.4])
    via_map = _single_follower(disc, avoid=True, steps=2500)
    via_sensor = _single_follower(disc, avoid=True, sensor="nearest", steps=2500)
    np.testing.assert_array_equal(via_map[0], via_sensor[0])
    block = np.array([[0.3, 0.4, 0.0, 0.0, 1.0, 0.0]])
    world = ObstacleWorld(follower_sensor="nearest", nearest_obstacles=2)
    offsets, mask = sensed_obstacle_points(block, np.zeros(1), world)
    np.testing.assert_array_equal(offsets, [[[0.3, 0.4], [0.0, 0.0]]])
    assert mask.tolist() == [[True, False]]


# ------------------------------------------------------------------ today's law unchanged
def _episode_observations(env, seed=0, steps=150):
    """Observations (T, 1, N, D) of the thesis task, driven by C1-FF."""
    driver = make_policy("pf_fbl_ff", env)
    obs, _ = env.reset(seed=seed)
    driver.reset(seed)
    rows = []
    for _ in range(steps):
        rows.append(np.stack([obs[a] for a in env.possible_agents])[None])
        obs, *_ = env.step(driver.act(obs))
    return np.array(rows, dtype=np.float64)


def test_no_avoidance_is_todays_law_bit_for_bit():
    env = fleet_env.parallel_env(n_followers=3)
    trace = _episode_observations(env)
    spec = EnvSpec.from_env(env)
    robot, layout = spec.robot, spec.layout
    shifted = EnvSpec.from_env(make_config(n_followers=3, obstacles=[[50.0, 50.0, 0.3]]))
    empty = (np.zeros((1, 3, 2, 2)), np.zeros((1, 3, 2), bool))
    for name in ("pf_fbl", "pf_fbl_ff"):
        policy, ablation = make_policy(name, env), make_policy(name, shifted,
                                                               obstacle_knowledge="none")
        blind = PotentialFieldPolicy(spec, policy.gains, obstacles=MapObstacles(lambda: empty))
        assert policy.obstacle_knowledge == "none" and ablation.obstacle_knowledge == "none"
        for p in (policy, ablation, blind):
            p.reset(0)
        for obs in trace:
            view = layout.unpack(obs)
            gradient = local_potential_gradient(
                view["relative_position"], view["neighbors"], view["neighbor_mask"],
                radius=spec.radius, side=spec.side, center_gain=10.0, agent_gain=30.0)
            ff = ((view["leader_velocity"], view["leader_acceleration"])
                  if name == "pf_fbl_ff" else (None, None))
            u = formation_acceleration(gradient, view["heading"], view["body_velocity"],
                                       nominal_inertia(robot), np.array([10.0, 6.0]),
                                       robot.offset, *ff)
            want = np.clip(linearizing_torques(u, view["body_velocity"], robot), -5.0, 5.0)
            for p in (policy, ablation, blind):
                np.testing.assert_array_equal(p.act_batch(obs), want)
    for name in ("nn_adaptive", "nn_pd"):
        policy = make_policy(name, env, backend="numpy")
        ablation = make_policy(name, shifted, backend="numpy", obstacle_knowledge="none")
        blind = NeuralAdaptivePolicy(spec, policy.reference, policy.neural, backend="numpy",
                                     obstacles=MapObstacles(lambda: empty))
        for p in (policy, ablation, blind):
            p.reset(0)
        for obs in trace:
            want = policy.act_batch(obs)
            np.testing.assert_array_equal(ablation.act_batch(obs), want)
            np.testing.assert_array_equal(blind.act_batch(obs), want)


# ------------------------------------------------------------------ make_policy
class _EnvWithMap:
    """A stand-in env: a config and a simulator exposing ``known_obstacles``."""

    def __init__(self, config, offsets, mask):
        self.config = config
        self.simulator = type("Sim", (), {"known_obstacles": lambda _: (offsets, mask)})()


def test_make_policy_defaults_and_errors():
    plain = make_config(n_followers=3)
    forest = make_config(n_followers=3, obstacles="forest")
    lidar = make_config(n_followers=3, obstacles="forest", follower_sensor="lidar")
    for name in ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd"):
        assert make_policy(name, plain).obstacle_knowledge == "none"
        unbound = make_policy(name, forest)   # a config has no map until one is bound
        assert unbound.obstacle_knowledge == "map"
        unbound.reset(0)
        with pytest.raises(ValueError, match="obstacle_knowledge='map'.*bind_obstacle_map"):
            unbound.act_batch(np.zeros((1, 3, EnvSpec.from_env(forest).layout.size)))
        with pytest.raises(ValueError, match="obstacle_knowledge: 'sensor'.*follower_sensor"):
            make_policy(name, forest, obstacle_knowledge="sensor")
        with pytest.raises(ValueError, match="invalid obstacle_knowledge"):
            make_policy(name, plain, obstacle_knowledge="radar")
        with pytest.raises(TypeError, match="obstacle_knowledge='map' or 'sensor'"):
            make_policy(name, plain, influence_distance=0.6)
        assert make_policy(name, forest, obstacle_knowledge="none").obstacle_knowledge == "none"
        assert make_policy(name, lidar, obstacle_knowledge="sensor").obstacle_knowledge == \
            "sensor"
    offsets, mask = np.zeros((1, 3, 4, 2)), np.zeros((1, 3, 4), bool)
    env = _EnvWithMap(forest, offsets, mask)
    policy = make_policy("pf_fbl", env, influence_distance=0.6)
    assert policy.obstacle_knowledge == "map" and policy.avoidance.influence_distance == 0.6
    assert policy.law_settings()[-2:] == ("map", AvoidanceGains(influence_distance=0.6))
    c2 = make_policy("nn_adaptive", env)
    assert c2.obstacle_knowledge == "map" and c2.backend == "numpy"   # auto: numpy
    assert make_policy("nn_adaptive", plain).backend == "compiled"
    with pytest.raises(ValueError, match="no obstacle avoidance"):
        make_policy("nn_pd", env, backend="compiled")
    wrong = make_policy("pf_fbl", _EnvWithMap(forest, offsets[:, :2], mask[:, :2]))
    wrong.reset(0)
    obs = np.zeros((1, 3, EnvSpec.from_env(forest).layout.size))
    obs[..., 2] = 1.0   # present followers
    with pytest.raises(ValueError, match="known_obstacles"):   # shapes checked
        wrong.act_batch(obs)


def test_a_non_finite_sensor_value_is_named():
    spec = EnvSpec(agents=("f0",), control_dt=0.01, torque_limit=5.0, radius=0.5, side=1.5,
                   layout=ObservationLayout(0, sensor="nearest", nearest_obstacles=1),
                   robot=RobotParams(),
                   world=ObstacleWorld(follower_sensor="nearest", nearest_obstacles=1))
    policy = PotentialFieldPolicy(spec, obstacles=SensorObstacles(spec.layout, spec.world))
    policy.reset(0)
    obs = np.zeros((1, 1, spec.layout.size))
    obs[..., 2] = 1.0
    obs[..., 13] = np.nan
    with pytest.raises(ValueError, match=r"field obstacles\[0\]\.y"):
        policy.act_batch(obs)
