"""Configs that would hang, exhaust memory or clip silently are refused at construction, naming
the field and the numbers (issue 11)."""

from __future__ import annotations

import numpy as np
import pytest

from fleet_env.config import (MAX_CONTROL_SUBSTEPS, MAX_EPISODE_STEPS, MAX_RUNAWAY_SPEED,
                              FleetConfig, make_config)
from fleet_env.scenarios import TrackSpec, build_leader_track, episode_steps


@pytest.mark.parametrize(("overrides", "match"), [
    (dict(scenario="victoria_park", victoria_park_window=(0.0, 1e9)), r"1\.641e\+05 env steps"),
    (dict(physics_dt=1e-5), r"3\.144e\+06 env steps"),
    (dict(leader_speed=1e-9), r"2\.094e\+11 env steps"),
    (dict(scenario="static", static_duration=1e300), "static_duration"),
    (dict(control_substeps=10**6), "MAX_CONTROL_SUBSTEPS = 1000"),
    (dict(runaway_speed=1e300), "MAX_RUNAWAY_SPEED"),
])
def test_episodes_past_the_size_limits_are_refused_with_the_numbers(overrides, match) -> None:
    """Before: the first reset ran for minutes, took GB, or raised MemoryError (15 TiB)."""
    with pytest.raises(ValueError, match=match):
        make_config(**overrides)


def test_the_size_check_counts_the_steps_the_track_has() -> None:
    for overrides in (dict(), dict(scenario="thesis_s1", leader_speed=0.3),
                      dict(scenario="static", static_duration=4.0)):
        spec = TrackSpec.of(make_config(**overrides))
        assert episode_steps(spec) == build_leader_track(make_config(**overrides)).n_steps


def test_the_limits_leave_room_for_the_scenarios_defaults() -> None:
    for scenario in ("thesis_s1", "thesis_s2", "static", "victoria_park"):
        steps = episode_steps(TrackSpec.of(FleetConfig(scenario=scenario)))
        assert 100 < steps < MAX_EPISODE_STEPS / 10
    FleetConfig(control_substeps=MAX_CONTROL_SUBSTEPS, physics_dt=1e-3)
    FleetConfig(runaway_speed=MAX_RUNAWAY_SPEED)
    assert np.isfinite(MAX_RUNAWAY_SPEED)


def test_the_observation_position_limit_grows_with_the_formation() -> None:
    """Before: at n = 1000 (r = 238.7 m) the observed r and positions were clipped to 100 m."""
    assert FleetConfig().observation_position_limit == 100.0          # default unchanged
    big = make_config(n_followers=1000, start_jitter=0.0)
    assert big.observation_position_limit == pytest.approx(2 * big.formation_extent)
    # the start ring grows with n (neighbours collision_distance apart), its centre with it
    assert big.formation_extent == pytest.approx(big.circumradius + 2 * big.start_ring_radius
                                                 + big.collision_distance)
    assert make_config(FleetConfig(), n_followers=1000, start_jitter=0.0) == big
    with pytest.raises(ValueError, match=r"observation_position_limit.*r = 238\.7 m.*got 100"):
        make_config(n_followers=1000, start_jitter=0.0, observation_position_limit=100.0)


def test_a_large_formation_is_observed_unclipped() -> None:
    import fleet_env

    env = fleet_env.parallel_env(n_followers=3, formation_side=200.0, sensing_range=200.0,
                                 scenario="static", static_duration=1.0, localization="truth")
    obs, _ = env.reset(seed=0)
    layout = env.simulator.layout
    r = env.config.circumradius
    assert r > 100.0
    for o in obs.values():
        assert o[layout.circumradius] == pytest.approx(r, rel=1e-6)
        assert o[layout.side_index] == pytest.approx(200.0)
