"""Rendering: rgb_array frames, the headless human window, views, layers and validation."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import fleet_env
from fleet_env.render import (FrameRenderer, Palette, RenderConfig, ScreenTransform,
                              snapshot_of, view_box)

SMALL = dict(width=160, height=120)
PALETTE = Palette()


def _near(frame, pixel, color, radius=1, tol=40):
    """Whether some pixel within ``radius`` of ``pixel`` (column, row) is close to ``color``."""
    c, r = np.rint(pixel).astype(int)
    patch = frame[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1]
    return bool((np.abs(patch.astype(int) - color).max(axis=-1) <= tol).any())


def _static_env(**render):
    return fleet_env.parallel_env(n_followers=3, scenario="static", max_cycles=30,
                                  localization="truth", render_mode="rgb_array",
                                  render_config=RenderConfig(**render))


def _body_point(state, body_scale=1.0):
    """A point inside a follower's drawn chassis: between the wheel axle and the CoM."""
    x, y, theta = state[:3]
    return np.array([x, y]) - 0.45 * body_scale * np.array([np.cos(theta), np.sin(theta)])


@pytest.mark.parametrize("make", [
    lambda: fleet_env.parallel_env(n_followers=3, max_cycles=30, render_mode="rgb_array",
                                   render_config=RenderConfig(**SMALL)),
    lambda: gym.make("fleet_env/LeaderFollower-v0", n_followers=3, max_cycles=30,
                     render_mode="rgb_array", render_config=RenderConfig(**SMALL)),
], ids=["parallel", "gymnasium"])
def test_rgb_array_frames_have_the_declared_shape_and_change(make):
    env = make()
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    assert env.metadata["render_fps"] == pytest.approx(20.0)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    for _ in range(20):
        if isinstance(env, gym.Env):
            env.step(np.tile([2.0, 1.0], 3))
        else:
            env.step({a: np.array([2.0, 1.0]) for a in env.agents})
    last = env.render()
    assert last.shape == first.shape and last.dtype == np.uint8
    assert np.abs(last.astype(int) - first).sum() > 0
    env.close()


def test_followers_are_drawn_where_they_are():
    box = (-4.0, 4.0, -3.0, 3.0)
    env = _static_env(width=320, height=240, view="fixed", world_box=box, show_text=False,
                      show_sensing=False, body_scale=1.0)
    poses = np.array([[-2.0, 1.5, 0.0], [2.0, 1.5, np.pi / 2], [0.5, -2.0, np.pi]])
    env.reset(seed=0, options={"follower_poses": poses})
    frame = env.render()
    transform = ScreenTransform.fit(box, (320, 240))
    for i, pose in enumerate(poses):
        column, row = np.rint(transform.to_pixels(_body_point(pose))).astype(int)
        assert tuple(frame[row, column]) == PALETTE.follower(i), i
    # and nothing follower-coloured where no follower is
    empty = np.rint(transform.to_pixels(np.array([3.3, -2.3]))).astype(int)
    assert tuple(frame[empty[1], empty[0]]) == PALETTE.background
    small = _static_env(width=320, height=240, view="fixed", world_box=box, show_text=False,
                        show_sensing=False, show_grid=False, body_scale=0.4)
    small.reset(seed=0, options={"follower_poses": poses})
    frame = small.render()
    for i, pose in enumerate(poses):
        inside, outside = (np.rint(transform.to_pixels(_body_point(pose, k))).astype(int)
                           for k in (0.4, 1.0))
        assert tuple(frame[inside[1], inside[0]]) == PALETTE.follower(i), i
        assert tuple(frame[outside[1], outside[0]]) != PALETTE.follower(i), i


def test_trails_remember_where_followers_were():
    box = (-4.0, 4.0, -3.0, 3.0)
    env = _static_env(width=320, height=240, view="fixed", world_box=box, show_text=False,
                      show_sensing=False, show_formation=False)
    poses = {"follower_poses": np.array([[-3.5, 2.0, 0.0], [-3.5, 0.0, 0.0], [-3.5, -2.0, 0.0]])}
    env.reset(seed=1, options=poses)
    start = env.simulator.follower_states[0, :, :2].copy()
    env.render()
    for _ in range(25):
        env.step({a: np.array([0.5, 0.5]) for a in env.agents})
        env.render()
    moved = env.simulator.follower_states[0, :, :2]
    assert np.linalg.norm(moved - start, axis=-1).min() > 0.3
    transform = ScreenTransform.fit(box, (320, 240))
    frame = env.render()
    # a straight drive: the trail passes here, behind the (about 1 m long) chassis
    midway = start + 0.3 * (moved - start)
    for i, point in enumerate(midway):
        assert _near(frame, transform.to_pixels(point), PALETTE.follower(i), radius=2), i
    no_trails = _static_env(width=320, height=240, view="fixed", world_box=box,
                            show_text=False, show_sensing=False, show_formation=False,
                            show_trails=False)
    no_trails.reset(seed=1, options=poses)
    for _ in range(25):
        no_trails.step({a: np.array([0.5, 0.5]) for a in no_trails.agents})
        no_trails.render()
    frame = no_trails.render()
    assert not any(_near(frame, transform.to_pixels(p), PALETTE.follower(i), radius=0, tol=10)
                   for i, p in enumerate(midway))


def test_follow_view_keeps_the_fleet_in_the_frame():
    env = fleet_env.parallel_env(n_followers=4, scenario="thesis_s2", max_cycles=200)
    env.reset(seed=0)
    config = RenderConfig(**SMALL)
    for _ in range(150):   # constant torques: the fleet drives off far from the leader
        env.step({a: np.array([0.3, 0.25]) for a in env.agents})   # (below runaway_speed)
    scene = snapshot_of(env.simulator)
    x_min, x_max, y_min, y_max = ScreenTransform.fit(view_box(scene, config),
                                                     (160, 120)).visible_box()
    for point in np.concatenate((scene.followers[:, :2], scene.leader_pose[None, :2])):
        assert x_min <= point[0] <= x_max and y_min <= point[1] <= y_max
    assert np.linalg.norm(scene.followers[:, :2] - scene.leader_pose[:2], axis=-1).max() > 5.0
    track = view_box(scene, RenderConfig(view="track"))
    assert track[0] <= scene.track_bounds[0] and track[1] >= scene.track_bounds[1]


def _scene_and_transform(**render):
    env = _static_env()
    env.reset(seed=0)
    scene = snapshot_of(env.simulator)
    config = RenderConfig(width=320, height=320, view="fixed", world_box=(-4, 4, -4, 4),
                          show_text=False, **render)
    return scene, config, ScreenTransform.fit(config.world_box, (320, 320))


def test_covariance_ellipse_is_drawn_only_for_a_nonzero_covariance():
    scene, config, transform = _scene_and_transform(show_sensing=False, show_formation=False)
    assert not scene.estimate_covariance.any()        # truth localization
    sigma = 0.4                                          # 3 sigma = 1.2 m along x
    noisy = dataclasses.replace(scene, estimate_covariance=np.diag([sigma**2, 0.01]))
    edge = scene.estimate_pose[:2] + np.array([3 * sigma, 0.0])  # end of the major axis
    color = PALETTE.covariance
    assert _near(FrameRenderer(config).draw(noisy), transform.to_pixels(edge), color, 2)
    assert not _near(FrameRenderer(config).draw(scene), transform.to_pixels(edge), color, 2)
    hidden = dataclasses.replace(config, show_covariance=False)
    assert not _near(FrameRenderer(hidden).draw(noisy), transform.to_pixels(edge), color, 2)


def test_landmarks_and_sensing_ranges_are_drawn_and_toggle():
    scene, config, transform = _scene_and_transform(show_formation=False)
    mapped, true = np.array([[3.0, 3.0]]), np.array([[3.0, -3.0], [3.0, 3.2]])
    scene = dataclasses.replace(scene, mapped_landmarks=mapped, true_landmarks=true)
    frame = FrameRenderer(config).draw(scene)
    assert _near(frame, transform.to_pixels(mapped[0]), PALETTE.mapped_landmark, 0, 10)
    assert _near(frame, transform.to_pixels(true[0]), PALETTE.true_landmark, 1)
    ring = scene.followers[0, :2] + np.array([0.0, scene.sensing_range])
    assert _near(frame, transform.to_pixels(ring), PALETTE.sensing, 1, 15)
    bare = FrameRenderer(dataclasses.replace(config, show_landmarks=False,
                                             show_sensing=False)).draw(scene)
    assert not _near(bare, transform.to_pixels(mapped[0]), PALETTE.mapped_landmark, 0, 10)
    assert not _near(bare, transform.to_pixels(ring), PALETTE.sensing, 1, 15)


def test_text_panel_shows_the_controller_name():
    scene, config, _ = _scene_and_transform()
    plain = FrameRenderer(dataclasses.replace(config, show_text=True)).draw(scene)
    named = FrameRenderer(dataclasses.replace(config, show_text=True,
                                              controller_name="C1-FF")).draw(scene)
    no_text = FrameRenderer(config).draw(scene)
    panel = (slice(0, 120), slice(0, 200))
    assert (plain[panel] != no_text[panel]).any()      # time and errors are written
    assert (named[panel] != plain[panel]).any()        # one more line: the controller
    corner = FrameRenderer(dataclasses.replace(config, show_text=True,
                                               text_corner="bottom-right")).draw(scene)
    assert (corner[panel] == no_text[panel]).all()
    assert (corner[-120:, -200:] != no_text[-120:, -200:]).any()


def test_human_mode_runs_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame
    env = fleet_env.parallel_env(n_followers=3, max_cycles=3, render_mode="human",
                                 render_config=RenderConfig(**SMALL))
    env.reset(seed=0)
    assert pygame.display.get_surface().get_size() == (160, 120)   # the window is open
    while env.agents:
        env.step({a: np.zeros(2) for a in env.agents})
    assert env.render() is None
    env.close()
    assert not pygame.display.get_init()
    genv = gym.make("fleet_env/LeaderFollower-v0", max_cycles=2, render_mode="human",
                    render_config=RenderConfig(**SMALL))
    genv.reset(seed=0)
    genv.step(np.zeros(6))
    genv.close()


def test_rgb_array_needs_no_display_and_nothing_loads_pygame_unasked():
    script = textwrap.dedent("""
        import sys
        import fleet_env
        env = fleet_env.parallel_env(max_cycles=5)
        env.reset(seed=0)
        env.step({a: [0.0, 0.0] for a in env.agents})
        assert env.render() is None
        assert "pygame" not in sys.modules and "matplotlib" not in sys.modules
        frame = fleet_env.parallel_env(max_cycles=5, render_mode="rgb_array")
        frame.reset(seed=0)
        import pygame
        assert frame.render().shape == (640, 640, 3)
        assert not pygame.display.get_init()
        print("ok")
    """)
    environ = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "DISPLAY",
                                                                 "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-c", script], env=environ, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


@pytest.mark.parametrize("mode", ["ansi", "rgb", ""])
def test_bad_render_mode_raises(mode):
    with pytest.raises(ValueError, match="render_mode"):
        fleet_env.parallel_env(render_mode=mode)
    with pytest.raises(ValueError, match="render_mode"):
        fleet_env.CentralizedFleetEnv(render_mode=mode)


def test_render_without_mode_warns_and_returns_none():
    env = fleet_env.parallel_env(max_cycles=5)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    with pytest.raises(ValueError, match="render_config"):
        fleet_env.parallel_env(render_config=RenderConfig())
    with pytest.raises(TypeError, match="RenderConfig"):
        fleet_env.parallel_env(render_mode="rgb_array", render_config={"width": 10})


@pytest.mark.parametrize("kwargs, field", [
    (dict(width=10), "width"), (dict(height=1.5), "height"), (dict(view="side"), "view"),
    (dict(view="fixed"), "world_box"), (dict(view="fixed", world_box=(1, 0, 0, 1)), "world_box"),
    (dict(world_box=(0, 1, 0, 1)), "world_box"), (dict(margin=-1.0), "margin"),
    (dict(min_span=0.0), "min_span"), (dict(body_scale=0), "body_scale"), (dict(show_grid=1), "show_grid"),
    (dict(trail_length=-1), "trail_length"), (dict(covariance_sigma=float("nan")),
                                               "covariance_sigma"),
    (dict(controller_name=3), "controller_name"), (dict(text_corner="top"), "text_corner"), (dict(palette=(0, 0, 0)), "palette"),
])
def test_render_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RenderConfig(**kwargs)


def test_palette_and_unknown_fields_are_checked():
    with pytest.raises(ValueError, match="palette.leader"):
        Palette(leader=(0, 0, 256))
    with pytest.raises(ValueError, match="palette.followers"):
        Palette(followers=())
    with pytest.raises(TypeError):
        RenderConfig(colour="red")
    with pytest.raises(ValueError, match="env_index"):
        snapshot_of(fleet_env.parallel_env().simulator, env_index=1)


@pytest.mark.parametrize("n", [3, 5])
def test_default_robot_size_keeps_robots_in_formation_apart(n):
    """At physical size the 1 m wide followers of the n = 3 formation (r = 0.87 m) overlap
    each other and hide the leader; the default scale fits every robot in a circle of
    CLEAR_FRACTION x min(r, L), and the leader shows between its followers."""
    from fleet_env.render.config import CLEAR_FRACTION

    env = fleet_env.parallel_env(n_followers=n, scenario="static", localization="truth",
                                 max_cycles=5, render_mode="rgb_array",
                                 render_config=RenderConfig(width=320, height=320,
                                                            show_text=False,
                                                            show_sensing=False))
    env.reset(seed=0)
    scene = snapshot_of(env.simulator)
    k = FrameRenderer(RenderConfig()).body_scale(scene)
    follower = np.hypot(scene.offset + 0.2, scene.half_axle + 0.05)   # farthest corner
    assert 0 < k < 1
    assert k * follower <= CLEAR_FRACTION * min(scene.radius, scene.side) + 1e-12
    assert 2 * k * follower < min(scene.radius, scene.side)              # a clear gap
    assert FrameRenderer(RenderConfig(body_scale=1.0)).body_scale(scene) == 1.0
    # the leader's body colour shows at the leader, with the followers in their slots
    poses = np.column_stack([scene.slots, np.full(n, scene.leader_pose[2])])
    env.reset(seed=0, options={"follower_poses": poses})
    frame = FrameRenderer(RenderConfig(width=320, height=320, show_text=False,
                                       show_sensing=False, show_trails=False)).draw(
        snapshot_of(env.simulator))
    transform = ScreenTransform.fit(view_box(snapshot_of(env.simulator), RenderConfig()),
                                    (320, 320))
    assert _near(frame, transform.to_pixels(scene.leader_pose[:2]), PALETTE.leader, 1)
