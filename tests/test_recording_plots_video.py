"""Episode records, the plots made from them, and episode videos (MP4/GIF, RecordVideo)."""

import gymnasium as gym
import numpy as np
import pytest

import fleet_env
from fleet_env.recording import EpisodeRecord, EpisodeRecorder, record_episode
from fleet_env.render import RenderConfig

STEPS = 40
TORQUES = np.array([[0.6, 0.2], [0.3, 0.5], [9.0, -9.0]])   # the last one gets clipped


def _dict_policy(obs):
    return {a: TORQUES[int(a.split("_")[1])] for a in obs}


def _flat_policy(obs):
    return TORQUES.reshape(-1)


@pytest.fixture(scope="module")
def record() -> EpisodeRecord:
    env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2", max_cycles=STEPS,
                                 localization="truth")
    return record_episode(env, _dict_policy, seed=3, label="constant")


def test_record_has_arrays_over_time(record):
    assert record.num_envs == 1 and record.n_steps == STEPS and record.n_followers == 3
    assert record.time.shape == (STEPS + 1,)
    np.testing.assert_allclose(np.diff(record.time), 0.05)
    assert record.follower_states.shape == (1, STEPS + 1, 3, 5)
    assert record.torques.shape == (1, STEPS, 3, 2) and record.rewards.shape == (1, STEPS, 3)
    np.testing.assert_allclose(record.torques[0, :, 2], np.tile([5.0, -5.0], (STEPS, 1)))
    assert record.step_infos["clipped_torques"][0, :, 2].tolist() == [2.0] * STEPS
    for key in ("radius_error", "shape_error", "potential_energy", "kinetic_energy"):
        assert record.metrics[key].shape == (1, STEPS + 1, 3)
    assert record.truncated.tolist() == [True] and not record.terminated.any()
    # the states are the simulated ones: follower 0 (equal-ish torques) moved forward
    assert np.linalg.norm(record.follower_states[0, -1, 0, :2]
                          - record.follower_states[0, 0, 0, :2]) > 0.1
    assert record.window("hold").all() and not record.window("moving").any()
    assert record.control_cost() == pytest.approx(
        [np.sum(record.torques**2) * record.control_dt])
    # truth localization: no NEES, no map; the estimate is the truth
    assert np.isnan(record.nees).all() and not record.map_size.any()
    assert record.landmarks(0)[0].shape == (0, 2)
    np.testing.assert_array_equal(record.estimate_error, 0.0)
    # the task's gains stand in for a plain callable's (it has no potential_gains)
    config = fleet_env.make_config()
    assert record.potential_gains == (config.center_gain, config.agent_gain)


def test_a_slam_episode_records_nees_map_and_landmarks():
    env = fleet_env.parallel_env(n_followers=3, max_cycles=STEPS, localization="ekf_slam")
    rec = record_episode(env, _dict_policy, seed=1)
    assert np.isfinite(rec.nees).any() and rec.map_size[0, -1] > 0
    mapped, true = rec.landmarks(0)
    assert mapped.shape == (int(rec.map_size[0, -1]), 2) and len(true) >= len(mapped)
    np.testing.assert_allclose(rec.estimate_error, rec.metrics["leader_estimate_error"][..., 0])
    assert rec.estimate_error[0, -1] > 0


def test_parallel_and_gymnasium_views_record_the_same_episode(record):
    genv = gym.make("fleet_env/LeaderFollower-v0", n_followers=3, scenario="thesis_s2",
                    max_cycles=STEPS, localization="truth")
    other = record_episode(genv, _flat_policy, seed=3)
    np.testing.assert_array_equal(other.follower_states, record.follower_states)
    np.testing.assert_array_equal(other.torques, record.torques)
    np.testing.assert_allclose(other.rewards, record.rewards)
    for key in record.metrics:
        np.testing.assert_allclose(other.metrics[key], record.metrics[key])


def test_record_round_trips_through_npz(record, tmp_path):
    loaded = EpisodeRecord.load(record.save(tmp_path / "episode.npz"))
    assert loaded.label == "constant" and loaded.agents == record.agents
    assert loaded.scenario == "thesis_s2" and loaded.truncated.all()
    assert loaded.potential_gains == record.potential_gains and loaded.diagnostics == {}
    np.testing.assert_array_equal(loaded.lyapunov(), record.lyapunov())
    np.testing.assert_array_equal(loaded.follower_states, record.follower_states)
    np.testing.assert_array_equal(loaded.step_infos["collisions"], record.step_infos["collisions"])


def test_recorder_checks_its_input():
    env = fleet_env.parallel_env(max_cycles=5)
    with pytest.raises(TypeError, match="FleetSimulator"):
        EpisodeRecorder(object())
    recorder = EpisodeRecorder(env.simulator)
    with pytest.raises(RuntimeError, match="start"):
        recorder.add(np.zeros((1, 3, 2)), {})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="metric"):
        recorder.start({})
    with pytest.raises(TypeError, match="simulator"):
        record_episode(object(), _dict_policy)
    with pytest.raises(TypeError, match="callable"):
        record_episode(env, "zero")
    short = record_episode(env, lambda o: {a: np.zeros(2) for a in o}, seed=0, max_steps=2)
    assert short.n_steps == 2 and not short.truncated.any()
    with pytest.raises(ValueError, match="episodes"):
        short.select([1])


# ---------------------------------------------------------------------- plots
def _labels(ax):
    return [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]


def test_trajectory_plot(record, tmp_path):
    from fleet_env.render import plots
    fig = plots.plot_trajectories(record)
    (ax,) = fig.axes
    assert _labels(ax) == ["leader (true)", "leader (estimate)", *record.agents]
    follower_line = next(line for line in ax.get_lines() if line.get_label() == "follower_0")
    np.testing.assert_allclose(follower_line.get_xydata(), record.follower_states[0, :, 0, :2])
    assert len(ax.patches) == 1            # the final desired polygon
    path = plots.save_figure(fig, tmp_path / "figs" / "trajectories.png")
    assert path.stat().st_size > 1000 and path.read_bytes()[:4] == b"\x89PNG"


def test_formation_error_plot(record):
    from fleet_env.render import plots
    fig = plots.plot_formation_errors(record)
    assert len(fig.axes) == 3
    for ax, (key, _) in zip(fig.axes, plots.ERROR_KEYS):
        assert _labels(ax) == [*record.agents, "RMS"]
        rms = ax.get_lines()[3].get_ydata()
        np.testing.assert_allclose(rms, record.fleet_rms(key)[0])


def test_effort_lyapunov_and_slam_plots(record):
    from fleet_env.render import plots
    effort = plots.plot_control_effort(record)
    assert len(effort.axes) == 2
    np.testing.assert_allclose(effort.axes[0].get_lines()[2].get_ydata(), 5.0)  # clipped
    cost = effort.axes[1].get_lines()[0].get_ydata()
    assert cost[-1] == pytest.approx(record.control_cost()[0])
    lyapunov = plots.plot_lyapunov(record)
    v = lyapunov.axes[0].get_lines()[0].get_ydata()
    np.testing.assert_allclose(v, record.lyapunov()[0])
    # with the task's gains (a plain callable policy), V~ is the infos' energies
    np.testing.assert_allclose(v, (record.metrics["potential_energy"]
                                   + record.metrics["kinetic_energy"]).sum(axis=-1)[0])
    slam = plots.plot_slam_error(record)
    assert len(slam.axes) == 2
    assert "truth" in slam.axes[1].texts[0].get_text()     # no NEES without SLAM
    low, high = plots.nees_band()
    assert low == pytest.approx(0.2158, abs=1e-3) and high == pytest.approx(9.348, abs=1e-3)


def test_nees_is_plotted_with_its_band_when_present(record):
    import dataclasses
    from fleet_env.render import plots
    with_nees = dataclasses.replace(record,
                                    nees=np.linspace(1.0, 4.0, record.n_steps + 1)[None])
    ax = plots.plot_slam_error(with_nees).axes[1]
    assert _labels(ax) == ["NEES"] and len(ax.patches) == 1 and not ax.texts


def test_summary_and_comparison_figures(record, tmp_path):
    from fleet_env.render import plots
    fig = plots.plot_episode(record)
    assert len(fig.axes) == 7 and "constant" in fig.get_suptitle()
    other = record_episode(fleet_env.parallel_env(n_followers=3, max_cycles=STEPS),
                           lambda o: {a: np.zeros(2) for a in o}, seed=4)
    comparison = plots.plot_comparison({"constant": record, "zero": other.select([0, 0])})
    ax, ax_cost = comparison.axes
    assert _labels(ax) == ["constant", "zero (mean of 2 episodes)"]
    assert ax.get_legend().get_title().get_text() == "shaded: min-max over the episodes"
    assert [p.get_height() for p in ax_cost.patches] == pytest.approx(
        [record.control_cost()[0], 0.0])
    assert plots.save_figure(comparison, tmp_path / "cmp.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="non-empty"):
        plots.plot_comparison({})
    with pytest.raises(TypeError, match="EpisodeRecord"):
        plots.plot_lyapunov({"time": []})


# ---------------------------------------------------------------------- video
SMALL = RenderConfig(width=96, height=64)


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_record_video_writes_a_readable_file(tmp_path, suffix):
    import imageio.v3 as iio
    from fleet_env.render.video import record_video
    env = fleet_env.parallel_env(n_followers=3, max_cycles=12, render_mode="rgb_array",
                                 render_config=SMALL)
    path, rec = record_video(env, _dict_policy, tmp_path / f"episode{suffix}", seed=0,
                             frame_every=3)
    assert rec.n_steps == 12 and path.stat().st_size > 0
    frames = iio.imread(path, index=None)
    assert frames.shape == (5, 64, 96, 3)          # reset + steps 3, 6, 9, 12
    assert np.abs(frames[-1].astype(int) - frames[0]).sum() > 0


def test_record_video_checks_its_input(tmp_path):
    from fleet_env.render.video import record_video, write_video
    env = fleet_env.parallel_env(max_cycles=3)
    with pytest.raises(ValueError, match="rgb_array"):
        record_video(env, _dict_policy, tmp_path / "a.gif")
    with pytest.raises(ValueError, match="suffix|end in"):
        write_video([np.zeros((8, 8, 3), np.uint8)], tmp_path / "a.avi", fps=5)
    with pytest.raises(ValueError, match="fps"):
        write_video([np.zeros((8, 8, 3), np.uint8)], tmp_path / "a.gif", fps=0)
    with pytest.raises(ValueError, match="uint8"):
        write_video([np.zeros((8, 8, 3))], tmp_path / "b.gif", fps=5)


def test_gymnasium_record_video_writes_a_playable_mp4(tmp_path):
    import imageio.v3 as iio
    from fleet_env.render.video import record_gym_video
    path, rec = record_gym_video("fleet_env/LeaderFollower-v0", _flat_policy, tmp_path / "video",
                                 seed=0, render_config=SMALL, n_followers=3, max_cycles=10)
    assert path.exists() and path.stat().st_size > 0 and rec.n_steps == 10
    frames = iio.imread(path, index=None)
    assert frames.shape[1:] == (64, 96, 3)
    # RecordVideo keeps reset + 10 step frames; moviepy's encoder may drop the last one
    assert 10 <= len(frames) <= 11
    assert np.abs(frames[-1].astype(int) - frames[0]).sum() > 0


def test_policy_objects_are_reset_with_the_seed_and_act():
    class Counting:
        def __init__(self):
            self.seeds, self.calls = [], 0

        def reset(self, seed=None):
            self.seeds.append(seed)

        def act(self, obs):
            self.calls += 1
            return {a: np.zeros(2) for a in obs}

    policy = Counting()
    rec = record_episode(fleet_env.parallel_env(max_cycles=4), policy, seed=7)
    assert policy.seeds == [7] and policy.calls == 4 == rec.n_steps


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_an_interrupted_video_leaves_no_file_and_encodes_nothing(tmp_path, suffix, monkeypatch):
    """Ctrl-C while recording: no truncated video under the final name, no temporary left,
    and the GIF's buffered frames are dropped instead of encoded (that took 14 s)."""
    from PIL import Image

    from fleet_env.render.video import VideoWriter, record_video

    saves = []
    original = Image.Image.save
    monkeypatch.setattr(Image.Image, "save",
                        lambda self, *a, **k: saves.append(a) or original(self, *a, **k))
    env = fleet_env.parallel_env(n_followers=3, max_cycles=40, render_mode="rgb_array",
                                 render_config=SMALL)
    steps = [0]

    def interrupted(observations):
        steps[0] += 1
        if steps[0] == 10:
            raise KeyboardInterrupt
        return _dict_policy(observations)

    with pytest.raises(KeyboardInterrupt):
        record_video(env, interrupted, tmp_path / f"episode{suffix}", seed=0)
    assert list(tmp_path.iterdir()) == [] and saves == []
    with VideoWriter(tmp_path / f"done{suffix}", fps=5) as writer:
        writer.append(np.zeros((8, 8, 3), np.uint8))
        assert [p.name for p in tmp_path.iterdir()] != [f"done{suffix}"]   # not yet there
    assert [p.name for p in tmp_path.iterdir()] == [f"done{suffix}"]


def test_a_controller_has_one_colour_in_every_figure(record):
    """The demo (C1, C1-FF, C2, C2-PD) and an evaluation (its own order, with learned
    policies) draw the same label in the same colour; other labels never take one of the
    reference controllers' colours."""
    from fleet_env.render import plots

    demo = plots.plot_comparison({"C1": record, "C1-FF": record, "C2": record})
    evaluation = plots.plot_comparison({"PPO": record, "C2": record, "C1": record})
    demo_lines = {ln.get_label(): ln.get_color() for ln in demo.axes[0].get_lines()}
    eval_lines = {ln.get_label(): ln.get_color() for ln in evaluation.axes[0].get_lines()}
    assert demo_lines["C1"] == eval_lines["C1"] and demo_lines["C2"] == eval_lines["C2"]
    assert eval_lines["PPO"] not in plots.LABEL_COLORS.values()
    assert plots.label_colors(["a", "b"]) == dict(zip("ab", plots.OTHER_COLORS))


def test_the_slam_panel_shows_nees_over_the_window_and_explains_it(record):
    """In the episode figure's SLAM panel the NEES (on a twin axis, drawn below) is not
    hidden by an opaque window shading, and one legend inside the axes names the shading."""
    import dataclasses

    from fleet_env.render import plots
    long = dataclasses.replace(record, hold_time=0.1 * record.time[-1],
                               nees=np.linspace(1.0, 4.0, record.n_steps + 1)[None])
    fig = plots.plot_episode(long)
    slam = fig.axes[5]
    spans = [p for ax in fig.axes[5:] for p in ax.patches if p.get_label().startswith(
        ("leader moving", "_window"))]
    assert spans and all(p.get_alpha() is not None and p.get_alpha() < 0.5 for p in spans)
    legend = slam.get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert plots.WINDOW_LABEL in texts and any("NEES" in t for t in texts)
    assert fig.axes[6].get_legend() is None                       # one legend, not two
