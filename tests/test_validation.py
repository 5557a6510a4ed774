"""The shared field checks (fleet_env.validation) and the configs that use them."""

import math

import numpy as np
import pytest

import fleet_env
from fleet_env.config import FleetConfig, RobotParams, SlamSettings
from fleet_env.validation import (FieldTypeError, check_array, check_choice, check_count,
                                  check_counts, check_covariance, check_flag, check_interval,
                                  check_number, check_pair, check_positive, check_probability)


@pytest.mark.parametrize("value", [3, 3.5, np.int64(3), np.int8(-2), np.float32(1.5),
                                   np.float64(2.0), np.array(0.25)])
def test_python_and_numpy_scalars_are_numbers(value):
    number = check_number("x", value)
    assert type(number) is float and number == float(value)


@pytest.mark.parametrize("value", [True, False, np.True_, "1.5", None, [1.0], np.ones(2)])
def test_non_numbers_are_type_errors_naming_the_field(value):
    with pytest.raises(TypeError, match="invalid robot.mass"):
        check_number("robot.mass", value)
    with pytest.raises(ValueError, match="invalid robot.mass"):   # also a ValueError
        check_positive("robot.mass", value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float32("nan")])
def test_nan_and_inf_are_not_finite_numbers(value):
    with pytest.raises(ValueError, match="finite"):
        check_number("x", value)
    with pytest.raises(ValueError, match="x"):
        check_positive("x", value, allow_zero=True)


def test_positive_bounds_and_infinity():
    assert check_positive("x", 0.0, allow_zero=True) == 0.0
    with pytest.raises(ValueError, match="> 0"):
        check_positive("x", 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        check_positive("x", -1e-12, allow_zero=True)
    assert check_positive("max_range", math.inf, allow_inf=True) == math.inf
    with pytest.raises(ValueError, match="NaN"):
        check_positive("max_range", math.nan, allow_inf=True)


def test_probability_and_counts():
    assert check_probability("p", np.float32(1.0)) == 1.0
    assert check_probability("p", 0) == 0.0
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        check_probability("p", 0.0, allow_zero=False)
    with pytest.raises(ValueError):
        check_probability("p", 1.0 + 1e-12)
    assert check_count("n", np.int64(3), 2) == 3 and type(check_count("n", np.int32(3))) is int
    for bad in (True, 3.0, np.float64(3.0), "3"):
        with pytest.raises(FieldTypeError, match="invalid n"):
            check_count("n", bad)
    with pytest.raises(ValueError, match=">= 2"):
        check_count("n", 1, 2)
    assert check_counts("layers", [64, np.int64(32)]) == (64, 32)
    for bad in ((), (64, 0), (64, True), 64):
        with pytest.raises(ValueError, match="layers"):
            check_counts("layers", bad)


def test_pairs_intervals_flags_choices():
    assert check_pair("gain", [np.float32(1.5), 2]) == (1.5, 2.0)
    for bad in ((1.0,), (1.0, math.nan), (True, 1.0), (-1.0, 1.0)):
        with pytest.raises(ValueError, match="gain"):
            check_pair("gain", bad)
    with pytest.raises(ValueError, match="> 0"):
        check_pair("gain", (0.0, 1.0), allow_zero=False)
    with pytest.raises(ValueError, match="low <= high"):
        check_interval("mass_range", (14.0, 10.0))
    assert check_flag("f", np.True_) is True
    with pytest.raises(TypeError, match="bool"):
        check_flag("f", 1)
    assert check_choice("mode", "a", ("a", "b")) == "a"
    with pytest.raises(ValueError, match=r"one of \('a', 'b'\)"):
        check_choice("mode", "c", ("a", "b"))


def test_arrays_and_covariances():
    np.testing.assert_array_equal(check_array("x0", [1, 2, 3], (3,)), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"x0: must have shape \(3,\)"):
        check_array("x0", np.zeros(2), (3,))
    with pytest.raises(ValueError, match=r"entry \(1,\) is nan"):
        check_array("x0", [0.0, math.nan, 0.0], (3,))
    assert np.isnan(check_array("x0", [0.0, math.nan, 0.0], (3,), finite=False)[1])
    with pytest.raises(TypeError, match="x0"):
        check_array("x0", ["a", "b", "c"], (3,))
    np.testing.assert_array_equal(check_covariance("P", np.eye(2), 2, definite=True), np.eye(2))
    with pytest.raises(ValueError, match="symmetric"):
        check_covariance("P", [[1.0, 0.5], [0.0, 1.0]], 2)
    with pytest.raises(ValueError, match="semi-definite"):
        check_covariance("P", -np.eye(2), 2)
    with pytest.raises(ValueError, match="positive definite"):
        check_covariance("R", np.zeros((2, 2)), 2, definite=True)


def test_env_takes_numpy_scalars_and_stores_python_numbers():
    env = fleet_env.parallel_env(n_followers=np.int64(3), formation_side=np.float32(1.5),
                                 max_cycles=np.int32(4))
    cfg = env.config
    assert cfg.n_followers == 3 and type(cfg.n_followers) is int
    assert cfg.formation_side == 1.5 and type(cfg.formation_side) is float
    assert type(cfg.max_cycles) is int and len(env.possible_agents) == 3
    assert FleetConfig(n_followers=np.int64(3)) == FleetConfig(n_followers=3)
    assert type(RobotParams(mass=np.float64(10.0)).mass) is float
    assert SlamSettings(pool_size=np.int64(4), seed=np.uint8(3)).pool_size == 4


@pytest.mark.parametrize("field, value", [
    ("formation_side", True), ("n_followers", True), ("n_neighbors", np.True_),
    ("effort_weight", False), ("max_cycles", True), ("leader_speed", math.inf),
    ("hold_time", math.nan), ("control_substeps", 5.0), ("terminate_on_collision", 1),
])
def test_bools_never_pass_as_numbers_nor_numbers_as_bools(field, value):
    with pytest.raises((ValueError, TypeError), match=field):
        fleet_env.parallel_env(**{field: value})


def test_render_options_share_the_checks():
    from fleet_env.render import RenderConfig
    from fleet_env.render.viewer import EnvViewer
    with pytest.raises(TypeError, match="fps"):
        EnvViewer("rgb_array", fps=True)           # True is not 1 frame per second
    assert EnvViewer("rgb_array", fps=np.float32(20.0)).fps == 20.0
    cfg = RenderConfig(width=np.int64(320), trail_length=np.int32(10))
    assert type(cfg.width) is int and cfg.trail_length == 10
    with pytest.raises(ValueError, match="show_grid"):
        RenderConfig(show_grid=1)
