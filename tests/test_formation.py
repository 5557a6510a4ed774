"""Potential fields and formation geometry, SPEC §3.1, §3.4, §7.3."""

import numpy as np
import pytest

from fleet_env.formation import (circumradius, formation_errors, formation_potential,
                                 polygon_offsets, potential_gradient, potential_shares,
                                 shape_name)

GAINS = dict(center_gain=10.0, agent_gain=30.0)


@pytest.mark.parametrize("n, ratio", [(3, 0.5774), (4, 0.7071), (5, 0.8507)])
def test_circumradius(n, ratio):
    assert circumradius(n, 1.0) == pytest.approx(ratio, abs=1e-4)


def test_shape_names():
    assert [shape_name(n) for n in (3, 4, 5, 7)] == ["star", "square", "pentagon", "circle"]


def test_gradient_matches_finite_differences(rng):
    n, side = 5, 1.5
    r = circumradius(n, side)
    for _ in range(5):
        p = rng.uniform(-1.5, 1.5, size=(n, 2))
        xc = rng.normal(size=2)
        grad = potential_gradient(p, xc, r, side, **GAINS)
        numeric = np.zeros_like(p)
        h = 1e-6
        for i in range(n):
            for k in range(2):
                dp = np.zeros_like(p)
                dp[i, k] = h
                numeric[i, k] = (formation_potential(p + dp, xc, r, side, **GAINS)
                                 - formation_potential(p - dp, xc, r, side, **GAINS)) / (2 * h)
        np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6)


def test_pair_forces_once_counted():
    """Two followers only: the pair term is 1/2 K_a (d - L)^2 once (SPEC §3.3, erratum 35)."""
    side = 1.5
    p = np.array([[0.0, 0.0], [1.0, 0.0]])
    r = circumradius(2, side)
    xc = p.mean(axis=0)
    total = formation_potential(p, xc, r, side, center_gain=0.0, agent_gain=30.0)
    assert total == pytest.approx(0.5 * 30.0 * 0.5**2)
    grad = potential_gradient(p, xc, r, side, center_gain=0.0, agent_gain=30.0)
    np.testing.assert_allclose(grad[0], [30.0 * 0.5, 0.0])   # pushes follower 0 away (-x)


def test_shares_sum_to_potential(rng):
    p = rng.normal(size=(4, 6, 2))
    xc = rng.normal(size=(4, 2))
    shares = potential_shares(p, xc, 1.2, 1.5, **GAINS)
    np.testing.assert_allclose(shares.sum(-1), formation_potential(p, xc, 1.2, 1.5, **GAINS))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 8])
def test_regular_polygon_is_zero_energy_equilibrium(n):
    side = 1.5
    xc = np.array([2.0, -1.0])
    p = xc + polygon_offsets(n, side, phase=0.37)
    r = circumradius(n, side)
    assert formation_potential(p, xc, r, side, **GAINS) == pytest.approx(0.0, abs=1e-20)
    np.testing.assert_allclose(potential_gradient(p, xc, r, side, **GAINS), 0.0, atol=1e-12)
    radius_e, spacing_e, shape_e, _ = formation_errors(p, xc, r, side)
    np.testing.assert_allclose([radius_e, spacing_e, shape_e], 0.0, atol=1e-12)


def test_shape_error_is_rotation_and_permutation_invariant(rng):
    n, side = 5, 1.5
    r = circumradius(n, side)
    xc = np.zeros(2)
    p = polygon_offsets(n, side) + rng.normal(scale=0.05, size=(n, 2))
    e = formation_errors(p, xc, r, side)
    angle = 0.9
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    perm = rng.permutation(n)
    e_rot = formation_errors((p @ rot.T)[perm], xc, r, side)
    for a, b in zip(e[:3], e_rot[:3]):
        np.testing.assert_allclose(np.sort(a), np.sort(b), atol=1e-12)
    # the fitted phase turns with the fleet, modulo the polygon's symmetry 2 pi / n
    shift = np.mod(e_rot[3] - e[3] - angle + np.pi / n, 2 * np.pi / n) - np.pi / n
    assert shift == pytest.approx(0.0, abs=1e-9)


def test_shape_error_detects_irregular_polygon():
    side = 1.5
    r = circumradius(4, side)
    # all four on the circle but bunched: radius error 0, shape error large
    angles = np.array([0.0, 0.5, 1.0, 1.5])
    p = r * np.stack((np.cos(angles), np.sin(angles)), -1)
    radius_e, spacing_e, shape_e, _ = formation_errors(p, np.zeros(2), r, side)
    np.testing.assert_allclose(radius_e, 0.0, atol=1e-12)
    assert np.sqrt(np.mean(shape_e**2)) > 0.3
    assert (spacing_e[:3] < 0).all()


def test_batched_errors_match_single(rng):
    p = rng.normal(size=(3, 4, 2))
    xc = rng.normal(size=(3, 2))
    batched = formation_errors(p, xc, 1.0, 1.5)
    for b in range(3):
        single = formation_errors(p[b], xc[b], 1.0, 1.5)
        for x, y in zip(batched, single):
            np.testing.assert_allclose(x[b], y)
