"""The leader's kinematic car and its path-tracking steering, compiled (SPEC §5.6).

Scalar math in numba: the car is driven once per track, and a random path or an
estimate-navigated leader needs a fresh track every episode, so the RK4 loop must cost a small
fraction of an episode's step time (benchmarks/leader_paths.py measures it).

The rear-axle kinematic car: ``x_dot = V cos phi``, ``y_dot = V sin phi``,
``phi_dot = V tan(alpha) / L_w``; poses are ``[x, y, phi]`` of the rear-axle centre x_c.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Path-tracking feedback of the leader's steering [1/m, 1]: with the car on the path it steers
#: exactly the curvature feedforward; where the path is tighter than the car can turn, the
#: steering saturates and these gains bring it back (a critically damped lateral loop).
LATERAL_GAIN = 6.0
HEADING_GAIN = 3.0
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _remainder(x: float) -> float:
    """``math.remainder(x, 2 pi)`` (IEEE remainder, exact: fmod is exact and the correction
    ``r -+ 2 pi`` of |r| in (pi, 2 pi) is exact by Sterbenz's lemma); a tie |r| = pi keeps r."""
    r = np.fmod(x, _TWO_PI)
    if abs(r) > 0.5 * _TWO_PI:
        r -= math.copysign(_TWO_PI, r)
    return r


@njit(cache=True, inline="always")
def steering(x: float, y: float, phi: float, ref_x: float, ref_y: float, ref_psi: float,
             ref_kappa: float, wheelbase: float, max_steering: float) -> float:
    """``alpha = atan(L_w kappa) - k_psi (phi - psi) - k_e e`` about the path reference
    ``[x, y, psi, kappa]`` at the same time (``e`` the lateral offset [m] in the path's
    frame), saturated at ``max_steering`` [rad]."""
    dx, dy = x - ref_x, y - ref_y
    lateral = -math.sin(ref_psi) * dx + math.cos(ref_psi) * dy
    heading_error = _remainder(phi - ref_psi)
    alpha = (math.atan(wheelbase * ref_kappa) - HEADING_GAIN * heading_error
             - LATERAL_GAIN * lateral)
    return min(max(alpha, -max_steering), max_steering)


@njit(cache=True, inline="always")
def _rate(phi: float, speed: float, alpha: float, wheelbase: float):
    return speed * math.cos(phi), speed * math.sin(phi), speed * math.tan(alpha) / wheelbase


@njit(cache=True)
def drive_on_truth(ref: np.ndarray, speed: np.ndarray, dt: float, substeps: int,
                   wheelbase: float, max_steering: float):
    """Drive the car along ``ref`` (2 F + 1, 4) = [x, y, psi, kappa] sampled at every RK4
    stage time (k, k + 1/2, k + 1 of the F = T substeps physics steps of ``dt`` [s]), steering
    on its true pose at every stage, with the speeds ``speed`` (2 F + 1,) [m/s] at the same
    times. Starts on ``ref[0]``.

    Returns poses (T + 1, 3) at the env steps, steering (T + 1,) [rad] at the env steps and
    the odometry (T, 2): [V, alpha] at each substep's midpoint averaged over the env step.
    """
    n_fine = (ref.shape[0] - 1) // 2
    n_steps = n_fine // substeps
    poses = np.empty((n_steps + 1, 3))
    alphas = np.zeros(n_steps + 1)
    odometry = np.zeros((n_steps, 2))
    x, y, phi = ref[0, 0], ref[0, 1], ref[0, 2]
    poses[0, 0], poses[0, 1], poses[0, 2] = x, y, phi
    for i in range(n_fine):
        a, b, c = 2 * i, 2 * i + 1, 2 * i + 2
        alpha = steering(x, y, phi, ref[a, 0], ref[a, 1], ref[a, 2], ref[a, 3], wheelbase,
                         max_steering)
        if i % substeps == 0:
            alphas[i // substeps] = alpha
        k1x, k1y, k1p = _rate(phi, speed[a], alpha, wheelbase)
        x2, y2, p2 = x + 0.5 * dt * k1x, y + 0.5 * dt * k1y, phi + 0.5 * dt * k1p
        alpha_mid = steering(x2, y2, p2, ref[b, 0], ref[b, 1], ref[b, 2], ref[b, 3],
                             wheelbase, max_steering)
        odometry[i // substeps, 0] += speed[b]
        odometry[i // substeps, 1] += alpha_mid
        k2x, k2y, k2p = _rate(p2, speed[b], alpha_mid, wheelbase)
        x3, y3, p3 = x + 0.5 * dt * k2x, y + 0.5 * dt * k2y, phi + 0.5 * dt * k2p
        k3x, k3y, k3p = _rate(p3, speed[b], steering(
            x3, y3, p3, ref[b, 0], ref[b, 1], ref[b, 2], ref[b, 3], wheelbase, max_steering),
            wheelbase)
        x4, y4, p4 = x + dt * k3x, y + dt * k3y, phi + dt * k3p
        k4x, k4y, k4p = _rate(p4, speed[c], steering(
            x4, y4, p4, ref[c, 0], ref[c, 1], ref[c, 2], ref[c, 3], wheelbase, max_steering),
            wheelbase)
        x = x + (dt / 6.0) * (k1x + 2 * k2x + 2 * k3x + k4x)
        y = y + (dt / 6.0) * (k1y + 2 * k2y + 2 * k3y + k4y)
        phi = phi + (dt / 6.0) * (k1p + 2 * k2p + 2 * k3p + k4p)
        if (i + 1) % substeps == 0:
            k = (i + 1) // substeps
            poses[k, 0], poses[k, 1], poses[k, 2] = x, y, phi
    last = ref.shape[0] - 1
    alphas[n_steps] = steering(x, y, phi, ref[last, 0], ref[last, 1], ref[last, 2],
                               ref[last, 3], wheelbase, max_steering)
    return poses, alphas, odometry / substeps


@njit(cache=True)
def drive_held(pose: np.ndarray, alpha: float, speed: np.ndarray, dt: float,
               wheelbase: float):
    """One env step of the car with the steering ``alpha`` [rad] held (zero-order hold) over
    its ``F`` RK4 substeps of ``dt`` [s]; ``speed`` (2 F + 1,) [m/s] at the stage times.

    Returns the pose (3,) after the step and the odometry [V, alpha] averaged over it (V at
    each substep's midpoint, as :func:`drive_on_truth` reports it).
    """
    x, y, phi = pose[0], pose[1], pose[2]
    n_fine = (speed.shape[0] - 1) // 2
    mean_speed = 0.0
    for i in range(n_fine):
        a, b, c = 2 * i, 2 * i + 1, 2 * i + 2
        k1x, k1y, k1p = _rate(phi, speed[a], alpha, wheelbase)
        k2x, k2y, k2p = _rate(phi + 0.5 * dt * k1p, speed[b], alpha, wheelbase)
        k3x, k3y, k3p = _rate(phi + 0.5 * dt * k2p, speed[b], alpha, wheelbase)
        k4x, k4y, k4p = _rate(phi + dt * k3p, speed[c], alpha, wheelbase)
        x = x + (dt / 6.0) * (k1x + 2 * k2x + 2 * k3x + k4x)
        y = y + (dt / 6.0) * (k1y + 2 * k2y + 2 * k3y + k4y)
        phi = phi + (dt / 6.0) * (k1p + 2 * k2p + 2 * k3p + k4p)
        mean_speed += speed[b]
    out = np.empty(3)
    out[0], out[1], out[2] = x, y, phi
    return out, np.array([mean_speed / n_fine, alpha])
