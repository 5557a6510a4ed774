"""Contact between followers, obstacles and each other (fleet_env.world.contact, docs/obstacles.md):
no passing through, separation, no energy from contact, and the kernel against numpy."""

import numpy as np
import pytest
from test_kernel import compare_backends

from fleet_env.config import make_config
from fleet_env.dynamics import PlantParams, kinetic_energy
from fleet_env.sim import FleetSimulator
from fleet_env.world.contact import clearances, contact_generalized_forces

WALL = [[3.0, y, 0.15] for y in np.arange(-3.0, 3.01, 0.15)]   # a wall at x = 3 m


def lone_robot(obstacles, backend="numba", **overrides):
    """One env whose follower 0 sits at the origin facing +x; the others far away."""
    cfg = make_config(localization="truth", scenario="static", obstacles=obstacles,
                      **overrides)
    sim = FleetSimulator(cfg, 1, backend=backend)
    sim.reset_env(0, np.random.default_rng(0))
    sim.follower_states[0] = 0.0
    sim.follower_states[0, 1:, 0] = -20.0
    sim.follower_states[0, 1:, 1] = np.linspace(-5.0, 5.0, cfg.n_followers - 1)
    return sim


def energy(sim):
    """Kinetic energy of follower 0 plus the spring energy stored in its contacts [J]."""
    cfg = sim.config
    x = sim.follower_states[0, :1]
    kinetic = kinetic_energy(x[:, 3:5], PlantParams.nominal(cfg, (1,)))[0]
    gap = clearances(x[:, :2], sim.world.discs[0], cfg.body_radius)[0]
    return kinetic + 0.5 * cfg.world.contact_stiffness * (np.minimum(gap, 0.0) ** 2).sum()


@pytest.mark.parametrize("heading", [0.0, 0.5])
def test_full_torque_into_a_wall_never_penetrates_past_the_documented_depth(heading):
    """From rest 2.5 m away, full torque on both wheels (200 N): the robot hits the wall at
    ~10 m/s; it stops within 0.1 m (docs/obstacles.md) and then rests on it at F / k."""
    sim = lone_robot(WALL)
    sim.follower_states[0, 0, 2] = heading
    torques = np.zeros((1, 3, 2))
    torques[0, 0] = 5.0
    deepest, touched = 0.0, 0.0
    for _ in range(100):
        result = sim.step(torques)
        deepest = min(deepest, result.column("min_obstacle_distance")[0, 0])
        touched = max(touched, result.column("obstacle_collisions")[0, 0])
    assert sim.follower_states[0, 0, 0] < 3.0 - 0.15
    assert -0.1 < deepest < -0.02       # it did hit, and not deeper than documented
    assert touched >= 1


def test_pushing_at_rest_penetrates_force_over_stiffness():
    sim = lone_robot([[1.0, 0.0, 0.3]])
    cfg = sim.config
    sim.follower_states[0, 0, 0] = 1.0 - 0.3 - cfg.body_radius   # just touching
    torques = np.zeros((1, 3, 2))
    torques[0, 0] = 2.0
    for _ in range(200):
        result = sim.step(torques)
    force = 2 * 2.0 / cfg.robot.wheel_radius
    np.testing.assert_allclose(-result.column("min_obstacle_distance")[0, 0],
                               force / cfg.world.contact_stiffness, rtol=0.02)


@pytest.mark.parametrize("damping", [400.0, 0.0])
def test_contact_alone_creates_no_energy(damping):
    """No torque, no friction: a robot coasting into a disc at 1 m/s. Kinetic plus spring
    energy never rises (RK4's error at the default step is dissipative), and it bounces
    back with at most the energy it came with."""
    sim = lone_robot([[1.5, 0.1, 0.3]], contact_damping=damping)
    sim.follower_states[0, 0, 3] = 1.0
    before = energy(sim)
    energies = [before]
    torques = np.zeros((1, 3, 2))
    for _ in range(60):
        sim.step(torques)
        energies.append(energy(sim))
    energies = np.array(energies)
    assert (np.diff(energies) <= 1e-9 * before).all()
    assert energies[-1] <= before
    assert sim.follower_states[0, 0, 3] < 0.0          # it did bounce
    if damping > 0:
        assert energies[-1] < 0.9 * before              # the damper took some


@pytest.mark.parametrize("heading", [0.0, np.pi / 4])
def test_two_robots_pushed_together_separate(heading):
    cfg = make_config(localization="truth", scenario="static", n_followers=2, contact=True)
    sim = FleetSimulator(cfg, 1)
    assert sim.world.size == 0      # no obstacles: the robots are bodies to each other
    sim.reset_env(0, np.random.default_rng(0))
    sim.follower_states[0] = 0.0
    sim.follower_states[0, 1, 0] = 2.0 * cfg.body_radius - 0.1    # 10 cm overlap
    sim.follower_states[0, :, 2] = heading
    for _ in range(40):
        result = sim.step(np.zeros((1, 2, 2)))
    gap = np.linalg.norm(np.diff(sim.follower_states[0, :, :2], axis=0))
    assert gap >= 2.0 * cfg.body_radius - 1e-3
    assert result.column("min_pair_distance")[0, 0] == pytest.approx(gap)


def test_contact_force_is_the_virtual_work_of_the_point_force():
    """Q = S^T f: the generalized force's power Q . nu equals f . p_dot."""
    rng = np.random.default_rng(3)
    state = rng.normal(size=(4, 3, 5))
    discs = np.concatenate((state[:, :2, :2] + rng.normal(scale=0.2, size=(4, 2, 2)),
                            np.full((4, 2, 1), 0.3)), axis=-1)
    present = np.ones((4, 3), dtype=bool)
    q = contact_generalized_forces(state, discs, present, 0.25, 2e4, 0.0, 0.8)
    assert np.abs(q).max() > 0
    # the same force computed in world frame from a finite difference of the spring energy
    theta, v, w = state[..., 2], state[..., 3], state[..., 4]
    p_dot = np.stack((v * np.cos(theta) - 0.8 * w * np.sin(theta),
                      v * np.sin(theta) + 0.8 * w * np.cos(theta)), -1)

    def spring_energy(points):
        gaps = clearances(points, discs, 0.25)
        pair = np.linalg.norm(points[..., :, None, :] - points[..., None, :, :], axis=-1)
        overlap = np.minimum(pair - 0.5, 0.0)
        overlap[..., np.arange(3), np.arange(3)] = 0.0
        return 0.5 * 2e4 * ((np.minimum(gaps, 0.0) ** 2).sum((-1, -2))
                            + 0.5 * (overlap ** 2).sum((-1, -2)))

    h = 1e-7
    moved = state[..., :2] + h * p_dot
    power_fd = -(spring_energy(moved) - spring_energy(state[..., :2])) / h
    np.testing.assert_allclose((q * state[..., 3:5]).sum((-1, -2)), power_fd, rtol=1e-4,
                               atol=1e-3)


@pytest.mark.parametrize("overrides", [
    dict(n_followers=3, obstacles=[[0.1, 1.7, 0.4], [-0.6, 0.8, 0.3]]),
    dict(n_followers=5, dynamics="unknown", obstacles=[[-0.2, 0.5, 0.4]],
         failures=((0.3, 2),)),
    dict(n_followers=3, contact=True, start_radius=0.2),
])
def test_kernel_matches_numpy_with_contact(overrides):
    """Discs on the start ring, so the followers touch them and each other."""
    compare_backends(make_config(max_cycles=40, **overrides))


@pytest.mark.parametrize("overrides", [
    dict(n_followers=3, obstacles="forest", follower_sensor="lidar", lidar_beams=12,
         scenario="thesis_s1"),
    dict(n_followers=4, obstacles="gate", follower_sensor="nearest", moving_obstacles=2,
         failures=((0.5, 1),)),
    dict(n_followers=3, obstacles="corridor", moving_obstacles=3, follower_sensor="lidar",
         leader_mode="reactive"),
])
def test_kernel_matches_numpy_with_layouts_movers_and_sensors(overrides):
    compare_backends(make_config(max_cycles=40, **overrides))
