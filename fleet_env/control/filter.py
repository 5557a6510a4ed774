"""Transformation filter J(theta) = Lambda S(q), SPEC §2 (thesis 4.7-4.11, corrected).

The filter maps body velocities ``nu = [v, omega]`` to the velocity of the reference point
``p = Lambda q``: ``p_dot = J(theta) nu`` with

``J = [[cos theta, -d sin theta], [sin theta, d cos theta]]``, ``det J = d`` (SPEC check 2.1),
``J^-1 = [[cos theta, sin theta], [-sin theta / d, cos theta / d]]``.

Two forms are given: the matrices (for analysis and tests) and ``apply_*`` functions that act
on vectors directly, which is what the batched controllers use. Every array is shaped
``(..., 2)`` (vectors) or ``(..., 2, 2)`` (matrices) with ``theta`` shaped ``(...)``.
"""

from __future__ import annotations

import numpy as np


def _check_offset(offset: float) -> None:
    # SPEC §2 / erratum 10: J is invertible iff d != 0.
    if not offset:
        raise ValueError("the filter needs a reference-point offset d != 0 (det J = d, SPEC §2)")


def filter_matrix(theta: np.ndarray, offset: float) -> np.ndarray:
    """``J(theta) = Lambda S(q)``, SPEC §2 (thesis 4.7), shaped (..., 2, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack((np.stack((c, -offset * s), -1), np.stack((s, offset * c), -1)), -2)


def filter_inverse(theta: np.ndarray, offset: float) -> np.ndarray:
    """``J(theta)^-1``, SPEC §2 (thesis 4.11, valid for d != 0), shaped (..., 2, 2)."""
    _check_offset(offset)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack((np.stack((c, s), -1), np.stack((-s / offset, c / offset), -1)), -2)


def filter_inverse_derivative(theta: np.ndarray, offset: float) -> np.ndarray:
    """``d J^-1 / d theta = [[-sin, cos], [-cos/d, -sin/d]]``, SPEC §4.3, shaped (..., 2, 2)."""
    _check_offset(offset)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack((np.stack((-s, c), -1), np.stack((-c / offset, -s / offset), -1)), -2)


def apply_filter(theta: np.ndarray, nu: np.ndarray, offset: float) -> np.ndarray:
    """``p_dot = J(theta) nu`` [m/s] for body velocities ``nu = [v, omega]`` (..., 2)."""
    c, s = np.cos(theta), np.sin(theta)
    v, omega = nu[..., 0], nu[..., 1]
    return np.stack((c * v - offset * s * omega, s * v + offset * c * omega), -1)


def apply_filter_transpose(theta: np.ndarray, vector: np.ndarray, offset: float) -> np.ndarray:
    """``J(theta)^T a``: a planar force ``a`` (..., 2) [N] as body force and moment [N, N m]."""
    c, s = np.cos(theta), np.sin(theta)
    ax, ay = vector[..., 0], vector[..., 1]
    return np.stack((c * ax + s * ay, offset * (c * ay - s * ax)), -1)


def apply_filter_inverse(theta: np.ndarray, vector: np.ndarray, offset: float) -> np.ndarray:
    """``J(theta)^-1 a`` for planar vectors ``a`` (..., 2), e.g. ``nu = J^-1 p_dot``."""
    _check_offset(offset)
    c, s = np.cos(theta), np.sin(theta)
    ax, ay = vector[..., 0], vector[..., 1]
    return np.stack((c * ax + s * ay, (c * ay - s * ax) / offset), -1)


def apply_filter_inverse_derivative(theta: np.ndarray, vector: np.ndarray, offset: float
                                    ) -> np.ndarray:
    """``(d J^-1 / d theta) a`` for planar vectors ``a`` (..., 2), SPEC §4.3 / §6.2."""
    _check_offset(offset)
    c, s = np.cos(theta), np.sin(theta)
    ax, ay = vector[..., 0], vector[..., 1]
    return np.stack((c * ay - s * ax, -(c * ax + s * ay) / offset), -1)


def filter_drift(theta: np.ndarray, nu: np.ndarray, offset: float) -> np.ndarray:
    """``Lambda S_dot nu = omega [-v sin - d omega cos, v cos - d omega sin]``, SPEC §2.

    Corrected thesis (4.9)/(4.10) (erratum 9: the printed ``nu_dot S`` is dimensionally
    invalid); with it ``p_ddot = J nu_dot + Lambda S_dot nu``.
    """
    c, s = np.cos(theta), np.sin(theta)
    v, omega = nu[..., 0], nu[..., 1]
    return omega[..., None] * np.stack((-v * s - offset * omega * c,
                                        v * c - offset * omega * s), -1)


def body_acceleration(inertial_acceleration: np.ndarray, theta: np.ndarray, nu: np.ndarray,
                      offset: float) -> np.ndarray:
    """``u = J^-1 (u_bar - Lambda S_dot nu)``, thesis (4.11) corrected (SPEC §2, check 2.2).

    Turns a commanded planar acceleration of the reference point ``u_bar`` (..., 2) [m/s^2]
    into the body acceleration ``u = nu_dot`` (..., 2) [m/s^2, rad/s^2] that, after feedback
    linearisation, makes ``p_ddot = u_bar`` (a holonomic double integrator).
    """
    return apply_filter_inverse(theta, inertial_acceleration - filter_drift(theta, nu, offset),
                                offset)
