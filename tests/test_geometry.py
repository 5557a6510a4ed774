"""The bottom-layer geometry helpers: the package's one ``wrap_angle`` and pairwise deltas."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet_env.geometry import pairwise_deltas, wrap_angle


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_same_direction(a: float) -> None:
    w = float(wrap_angle(a))
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


@settings(max_examples=300, deadline=None)
@given(st.floats(-math.pi, math.pi, exclude_min=True))
def test_wrap_angle_leaves_wrapped_angles_unchanged_bit_for_bit(a: float) -> None:
    # mod(a + pi, 2 pi) - pi, the formula this replaced, rounds e.g. 1e-20 to 0
    assert float(wrap_angle(a)) == a


def test_wrap_angle_edges_are_half_open_at_minus_pi() -> None:
    pi = math.pi
    got = wrap_angle(np.array([pi, -pi, 3 * pi, -3 * pi, 2 * pi, -2 * pi, 0.0, -0.0, 1e-20]))
    np.testing.assert_array_equal(got, [pi, pi, pi, pi, 0.0, 0.0, 0.0, 0.0, 1e-20])
    assert wrap_angle(np.nextafter(-pi, 0.0)) == np.nextafter(-pi, 0.0)
    assert wrap_angle(np.nextafter(pi, 4.0)) < -pi + 1e-12


def test_wrap_angle_large_angles_and_shapes() -> None:
    turns = np.arange(-1000, 1001)
    np.testing.assert_allclose(wrap_angle(0.5 + 2 * np.pi * turns), 0.5, atol=1e-9)
    grid = np.linspace(-50.0, 50.0, 24).reshape(2, 3, 4)
    wrapped = wrap_angle(grid)
    assert wrapped.shape == (2, 3, 4) and wrapped.dtype == np.float64
    assert np.all((wrapped > -np.pi) & (wrapped <= np.pi))
    np.testing.assert_allclose(np.exp(1j * wrapped), np.exp(1j * grid), atol=1e-12)
    assert wrap_angle(7.0).shape == () and wrap_angle([1, 2]).dtype == np.float64
    for bad in (math.nan, math.inf, -math.inf):
        with np.errstate(invalid="ignore"):   # inf - inf: numpy's invalid-value warning
            assert np.isnan(wrap_angle(bad)) and np.isnan(wrap_angle([bad])).all()


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.pi, -math.pi, 3 * math.pi,
                                                          np.nextafter(-math.pi, 0.0),
                                                          np.nextafter(math.pi, 4.0)])))
def test_wrap_angle_scalar_and_array_paths_agree(a: float) -> None:
    assert float(wrap_angle(a)) == float(wrap_angle(np.array([a, 0.0]))[0])


def test_pairwise_deltas() -> None:
    p = np.array([[[0.0, 0.0], [1.0, 2.0], [-1.0, 0.5]]])
    d = pairwise_deltas(p)
    assert d.shape == (1, 3, 3, 2)
    np.testing.assert_array_equal(d[0, 1, 2], p[0, 1] - p[0, 2])
    np.testing.assert_array_equal(d[0].diagonal(axis1=0, axis2=1), 0.0)
    np.testing.assert_array_equal(d, -np.swapaxes(d, -3, -2))
