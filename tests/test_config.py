"""Configuration: typed, validated, every field a keyword argument of every view."""

import dataclasses

import gymnasium as gym
import pytest

import fleet_env
from fleet_env.config import FleetConfig, RobotParams, make_config


@pytest.mark.parametrize("field, value", [
    ("n_followers", 1), ("n_followers", 2.5), ("scenario", "thesis_s9"), ("dynamics", "fuzzy"),
    ("localization", "gps"), ("formation_side", -1.0), ("formation_side", float("nan")),
    ("sensing_range", 1.0), ("n_neighbors", 0), ("control_substeps", 0), ("max_cycles", 0),
    ("effort_weight", -0.1), ("mass_range", (14.0, 10.0)), ("terminate_on_collision", 1),
    ("start_jitter", 0.5),
])
def test_invalid_field_raises_value_error_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        FleetConfig(**{field: value})


def test_invalid_robot_parameter_names_it():
    with pytest.raises(ValueError, match="robot.mass"):
        RobotParams(mass=0.0)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="n_follower"):
        fleet_env.parallel_env(n_follower=3)


def test_fields_are_keyword_arguments_of_every_view():
    kwargs = dict(n_followers=4, formation_side=2.0, sensing_range=4.0, effort_weight=0.1)
    par = fleet_env.parallel_env(**kwargs)
    aec = fleet_env.env(**kwargs)
    single = gym.make("fleet_env/LeaderFollower-v0", **kwargs)
    for cfg in (par.config, aec.unwrapped.config, single.unwrapped.config):
        assert dataclasses.asdict(cfg) == dataclasses.asdict(FleetConfig(**kwargs))


def test_config_is_frozen_and_derived_values():
    cfg = FleetConfig(n_followers=4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.n_followers = 5
    assert cfg.circumradius == pytest.approx(1.0607, abs=1e-4)
    assert cfg.control_dt == pytest.approx(0.05)


def test_make_config_accepts_lists_for_ranges():
    assert make_config(mass_range=[9.0, 11.0]).mass_range == (9.0, 11.0)


def test_formation_potential_gains_have_one_home():
    from fleet_env.control import FormationGains, ReferenceGains
    from fleet_env.formation import PotentialGains
    cfg = FleetConfig()
    assert cfg.potential == PotentialGains() and (cfg.center_gain, cfg.agent_gain) == (10.0, 30.0)
    for gains_type in (FormationGains, ReferenceGains):   # one type, defaults and checks
        gains = gains_type()
        assert isinstance(gains, PotentialGains)
        assert (gains.center_gain, gains.agent_gain) == (cfg.center_gain, cfg.agent_gain)
        with pytest.raises(ValueError, match=f"{gains_type.__name__}.agent_gain"):
            gains_type(agent_gain=-1.0)
    # the flat keywords of every view set the nested block
    env = fleet_env.parallel_env(center_gain=12.0, agent_gain=20.0)
    assert env.config.potential == PotentialGains(center_gain=12.0, agent_gain=20.0)
    single = gym.make("fleet_env/LeaderFollower-v0", center_gain=13.0)
    assert single.unwrapped.config.center_gain == 13.0
    both = make_config(make_config(agent_gain=1.0), center_gain=2.0)
    assert both.potential == PotentialGains(center_gain=2.0, agent_gain=1.0)
    with pytest.raises(ValueError, match="center_gain"):
        make_config(center_gain=0.0)
