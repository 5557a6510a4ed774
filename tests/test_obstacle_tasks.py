"""The obstacle tasks as users run them (issue 13, docs/obstacles.md): Gymnasium's and SB3's
checkers, the vector env against the ParallelEnv per sub-env, the task being real for the
reference controllers, and bad obstacle input named. (The PettingZoo API tests of every named
task are in tests/test_fleet_env.py.)"""

import gymnasium as gym
import numpy as np
import pytest

import fleet_env
from fleet_env.control.policies.registry import make_policy
from fleet_env.presets import TASKS

OBSTACLE_TASKS = sorted(t for t in TASKS if t.rstrip("35") in ("forest", "corridor", "gate",
                                                               "traffic"))
TRUTH = dict(localization="truth")
CONTROL_DT = 0.05
#: the moving window of the forest episodes [s]: the leader cruises (S2's 30 s hold and 5 s
#: ramp are over) until its stop at 132.5 s
WINDOW = (35.0, 130.0)


def test_the_eight_obstacle_tasks_exist():
    assert OBSTACLE_TASKS == sorted(f"{kind}{n}" for kind in ("forest", "corridor", "gate",
                                                              "traffic") for n in (3, 5))


@pytest.mark.parametrize("task", OBSTACLE_TASKS)
def test_gymnasium_check_env_on_every_obstacle_task(task):
    from gymnasium.utils.env_checker import check_env
    env = gym.make(TASKS[task].env_id, max_cycles=50, **TRUTH)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    env.close()


@pytest.mark.parametrize("task", ["traffic3", "gate5"])
def test_vector_env_equals_the_parallel_env_per_sub_env(task):
    """Movers, the lidar and contact: sub-env b of the vector env is the ParallelEnv reset
    with seed 7 + b, step for step."""
    b_count = 2
    vec = fleet_env.vector_env(num_envs=b_count, task=task, **TRUTH)
    pars = [fleet_env.parallel_env(task=task, **TRUTH) for _ in range(b_count)]
    obs, _ = vec.reset(seed=7)
    agents = pars[0].possible_agents
    refs = [p.reset(seed=7 + b)[0] for b, p in enumerate(pars)]
    for b, ref in enumerate(refs):
        np.testing.assert_array_equal(obs[b], np.concatenate([ref[a] for a in agents]))
    np.testing.assert_array_equal(vec.unwrapped.obstacles[1], pars[1].obstacles)
    rng = np.random.default_rng(0)
    for _ in range(60):
        action = rng.uniform(-5, 5, (b_count, 2 * len(agents))).astype(np.float32)
        obs, reward, _, _, infos = vec.step(action)
        for b, par in enumerate(pars):
            p_obs, p_rew, *_ , p_infos = par.step(
                {a: action[b, 2 * i:2 * i + 2] for i, a in enumerate(agents)})
            np.testing.assert_array_equal(obs[b], np.concatenate([p_obs[a] for a in agents]))
            assert reward[b] == pytest.approx(sum(p_rew.values()), rel=1e-6)
            for key in ("obstacle_collisions", "min_obstacle_distance"):
                np.testing.assert_array_equal(infos[key][b], [p_infos[a][key] for a in agents])
    np.testing.assert_array_equal(vec.unwrapped.obstacles[0], pars[0].obstacles)


def forest_episode(task, seed, act=None, **policy_overrides):
    """One whole S2 episode of ``task``: contact follower-steps, the smallest clearance [m]
    and the mean shape error over the moving window [m]. ``act``: a callable obs -> actions
    (default: C1-FF with ``policy_overrides``)."""
    env = fleet_env.parallel_env(task=task, **TRUTH)
    if act is None:
        policy = make_policy("pf_fbl_ff", env, **policy_overrides)
        policy.reset(seed)
        act = policy.act
    obs, _ = env.reset(seed=seed)
    contacts, clearance, errors, t = 0.0, np.inf, [], 0
    while env.agents:
        obs, _, _, _, infos = env.step(act(obs))
        t += 1
        for info in infos.values():
            contacts += info["obstacle_collisions"]
            clearance = min(clearance, info["min_obstacle_distance"])
            if WINDOW[0] <= t * CONTROL_DT <= WINDOW[1]:
                errors.append(info["shape_error"])
    return contacts, clearance, float(np.mean(errors))


@pytest.mark.parametrize("seed", [0, 2])
def test_the_forest_is_real_c1_ff_avoids_with_the_map_and_collides_without(seed):
    """C1-FF knowing the map drives S2 through the forest without touching a tree, the
    formation bent but held: its moving-window shape error stays below L / 4 = 0.375 m
    (every follower nearer its own vertex than a neighbour's; 0.15-0.25 m measured, against
    0.01-0.05 m without obstacles). The same controller without the repulsion is in
    contact for hundreds of follower-steps."""
    contacts, clearance, error = forest_episode("forest3", seed, obstacle_knowledge="map")
    assert contacts == 0 and clearance > 0.0
    assert error < 0.375
    blind, blind_clearance, _ = forest_episode("forest3", seed, obstacle_knowledge="none")
    assert blind > 50 and blind_clearance < 0.0


def test_a_random_policy_collides_in_the_forest():
    rng = np.random.default_rng(0)
    contacts = sum(forest_episode("forest3", seed, act=lambda obs: {
        a: rng.uniform(-5, 5, 2).astype(np.float32) for a in obs})[0] for seed in (0, 1, 2))
    assert contacts > 0


def test_the_lidar_sees_what_is_around_a_follower():
    """Each follower's lidar block (the last 16 entries) is in [0, 1]; a follower placed
    next to a tree sees it at the analytic range on the beam pointing at it."""
    env = fleet_env.parallel_env(n_followers=3, obstacles=[[2.0, 0.0, 0.5]],
                                 follower_sensor="lidar", lidar_beams=16, **TRUTH)
    env.reset(seed=0)
    sim = env.unwrapped._episode.sim
    sim.follower_states[0] = [[0.0, 0.0, np.pi / 2, 0, 0], [-5, 5, 0, 0, 0], [-5, -5, 0, 0, 0]]
    obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    lidar = obs["follower_0"][sim.layout.lidar]
    assert lidar.min() >= 0.0 and lidar.max() <= 1.0
    # heading +y: the tree at +x is on the beam at body angle -pi/2, i.e. beam 12 of 16
    np.testing.assert_allclose(lidar[12] * 3.0, 2.0 - 0.5, atol=1e-3)
    assert np.isclose(lidar, 1.0).sum() == 15


@pytest.mark.parametrize("value, field", [
    ([[0.0, 0.0]], "obstacles"),
    ([[0.0, 0.0, -0.2]], r"obstacles\[0\] radius"),
    ([[1.0, 2.0, 0.3], [np.nan, 0.0, 0.3]], r"obstacles\[1\]"),
    ([[np.inf, 0.0, 0.3]], r"obstacles\[0\]"),
    ("swamp", "obstacles"),
])
def test_bad_obstacle_arrays_name_the_field(value, field):
    with pytest.raises(ValueError, match=field):
        fleet_env.parallel_env(obstacles=value)


@pytest.mark.parametrize("overrides, field", [
    (dict(moving_obstacles=-1), "moving_obstacles"),
    (dict(follower_sensor="sonar"), "follower_sensor"),
    (dict(lidar_beams=0), "lidar_beams"),
    (dict(lidar_range=-3.0), "lidar_range"),
    (dict(contact_stiffness=0.0), "contact_stiffness"),
])
def test_bad_obstacle_settings_name_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        fleet_env.make_config(**overrides)


def _colour_pixels(frame, colour):
    return int((np.abs(frame.astype(int) - colour).sum(axis=-1) < 8).sum())


def test_frames_draw_the_obstacles_the_contacts_and_the_lidar_toggle():
    from fleet_env.render import RenderConfig, snapshot_of
    palette = RenderConfig().palette
    frames = {}
    for lidar in (True, False):
        env = fleet_env.parallel_env(obstacles=[[0.0, 0.5, 0.4]], moving_obstacles=1,
                                     follower_sensor="lidar", render_mode="rgb_array",
                                     render_config=RenderConfig(show_lidar=lidar,
                                                                show_landmarks=False),
                                     **TRUTH)
        env.reset(seed=0)
        sim = env.unwrapped._episode.sim
        sim.follower_states[0, 0, :2] = [0.0, 0.5 - 0.4 - 0.2]      # 5 cm into the disc
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        frames[lidar] = env.render()
    with_rays = frames[True]
    assert _colour_pixels(with_rays, palette.obstacle) > 50      # the static disc
    scene = snapshot_of(sim)                                    # the mover is in the scene
    assert scene.movers == 1 and len(scene.obstacles) == 2 and scene.touching[0]
    assert _colour_pixels(with_rays, palette.contact) > 0        # follower_0's contact ring
    assert _colour_pixels(with_rays, palette.lidar) > _colour_pixels(frames[False],
                                                                     palette.lidar) + 50


def test_c2_does_not_diverge_on_traffic_with_the_capped_leakage(monkeypatch):
    """Seed 100013 of traffic3 made C2's weights non-finite (the explicit e-modification step
    flipping and amplifying them when the repulsion made r_nu jump, fleet_env.control.neural).
    With the capped leakage the episode completes; with the cap removed it diverges again."""
    from baselines.evaluation.harness import FIRST_SEED, Case, evaluate
    from fleet_env.control.policies import neural_adaptive

    case = Case("thesis_s2", "known", 3, task="traffic3")

    def run():
        factory = {"C2": lambda config: make_policy("nn_adaptive", config,
                                                    obstacle_knowledge="map")}
        return evaluate(factory, cases=[case], seeds=[FIRST_SEED + 13],
                        keep_records=None).result(case, "C2")

    cell = run()
    assert not cell.failure and np.isfinite(cell.values["shape_rms_moving"]).all()
    uncapped = neural_adaptive.tuning_rates
    monkeypatch.setattr(neural_adaptive, "tuning_rates",
                        lambda *args, step=0.0, **kwargs: uncapped(*args, **kwargs))
    with np.errstate(over="ignore", invalid="ignore"):    # the divergence itself
        assert "diverged" in (run().failure or "")
