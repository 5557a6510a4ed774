"""Process and observation models of the leader's EKF-SLAM, SPEC §5.1–5.3 / thesis (3.43)–(3.47).

Everything here is a pure function of arrays, vectorised over leading dimensions.

Notation (thesis symbols, SPEC §0): the vehicle state is ``x_v = [x, y, φ]`` of the *tracked
point* (the laser for the car-like leader), ``u`` the odometry input, ``T`` the step [s],
``ρ, β`` the range and bearing of a landmark ``m = [m_x, m_y]``.

A motion model is described by the body-frame velocity ("twist") of the tracked point,
``ξ(u) = [v_forward, v_left, ω]``, which depends on the input only. The world-frame rates are
``[ẋ, ẏ, φ̇] = R(φ) ξ(u)``, and the Euler step of SPEC (3.46) is
``x_v(k) = x_v(k−1) + T R(φ(k−1)) ξ(u(k−1))``. Both models of the SPEC have this form, and it
gives ``F_x = I + [−Δy, Δx, 0]ᵀ e_φᵀ`` for any such model (SPEC §5.1), which
:mod:`fleet_env.slam.prediction` uses to predict many steps at once.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fleet_env.geometry import wrap_angle
from fleet_env.validation import check_number, check_positive

__all__ = [
    "CarLikeModel",
    "MotionModel",
    "SensorLimits",
    "UnicycleModel",
    "inverse_observation_jacobians",
    "inverse_observe",
    "observation_jacobians",
    "observe",
    "observe_with_jacobian",
]


@dataclass(frozen=True, kw_only=True)
class SensorLimits:
    """Where the range–bearing sensor can see (used to gate observations and count visits).

    Parameters
    ----------
    max_range : float
        Largest usable range [m]; ``inf`` for no limit.
    min_range : float
        Smallest usable range [m] (> 0 readings below it are discarded).
    half_fov : float
        Half the field of view [rad], in (0, π]; bearings with ``|β| > half_fov`` are outside.
    """

    max_range: float = math.inf
    min_range: float = 0.0
    half_fov: float = math.pi

    def __post_init__(self) -> None:
        check_positive("max_range", self.max_range, allow_inf=True)
        check_positive("min_range", self.min_range, allow_zero=True)
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range must be < max_range, got {self.min_range} >= {self.max_range}")
        if not 0.0 < float(self.half_fov) <= math.pi:
            raise ValueError(f"half_fov must lie in (0, pi], got {self.half_fov}")

    def contains(self, z: np.ndarray) -> np.ndarray:
        """Return a mask (...,) of observations ``z`` (..., 2) = (ρ [m], β [rad]) inside the limits."""
        rho, beta = z[..., 0], z[..., 1]
        return (rho >= self.min_range) & (rho <= self.max_range) & (np.abs(beta) <= self.half_fov)


def body_to_world(phi: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """World-frame rates ``R(φ) ξ`` (..., 3) of body twists ``ξ`` (..., 3) at headings ``φ`` (...)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * xi[..., 0] - s * xi[..., 1], s * xi[..., 0] + c * xi[..., 1], xi[..., 2]], axis=-1)


class MotionModel(ABC):
    """A vehicle whose tracked point moves with a body twist ``ξ(u)`` that depends on the input only.

    Subclasses implement :meth:`twist` and :meth:`twist_jacobian`; the Euler step of SPEC (3.46)
    and its Jacobians follow from them (:meth:`step`, :meth:`jacobians`).
    """

    input_names: ClassVar[tuple[str, str]] = ("u0", "u1")

    @abstractmethod
    def twist(self, u: np.ndarray) -> np.ndarray:
        """Body twist ``ξ = [v_forward [m/s], v_left [m/s], ω [rad/s]]`` (..., 3) for inputs ``u`` (..., 2)."""

    @abstractmethod
    def twist_jacobian(self, u: np.ndarray) -> np.ndarray:
        """Jacobian ``∂ξ/∂u`` (..., 3, 2) of :meth:`twist`."""

    def check_input(self, u: np.ndarray) -> None:
        """Raise ``ValueError`` if an input (..., 2) is outside the model's domain (default: non-finite)."""
        if not np.all(np.isfinite(u)):
            raise ValueError(f"odometry input ({', '.join(self.input_names)}) must be finite")

    def step(self, x_v: np.ndarray, u: np.ndarray, dt: float | np.ndarray) -> np.ndarray:
        """Euler process model, SPEC §5.1 / thesis (3.46) corrected: ``x_v + T R(φ) ξ(u)``, φ wrapped.

        Parameters
        ----------
        x_v : ndarray, shape (..., 3)
            State ``[x [m], y [m], φ [rad]]`` of the tracked point.
        u : ndarray, shape (..., 2)
            Odometry input (model specific units).
        dt : float or ndarray, shape (...)
            Step ``T`` [s].
        """
        x_v = np.asarray(x_v, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        T = np.asarray(dt, dtype=np.float64)[..., None]
        # SPEC erratum 17: T multiplies the whole rate, offset terms included, and the heading row
        # is φ(k−1) + T·φ̇ (thesis (3.46) prints neither).
        x_new = x_v + T * body_to_world(x_v[..., 2], self.twist(u))
        x_new[..., 2] = wrap_angle(x_new[..., 2])
        return x_new

    def jacobians(
        self, x_v: np.ndarray, u: np.ndarray, dt: float | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians of :meth:`step`, SPEC §5.1: ``F_x = ∂x_v(k)/∂x_v(k−1)`` (..., 3, 3), ``F_u`` (..., 3, 2).

        ``F_x = [[1, 0, −T ẏ], [0, 1, T ẋ], [0, 0, 1]]`` and ``F_u = T R₃(φ) ∂ξ/∂u``.
        """
        x_v = np.asarray(x_v, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        T = np.asarray(dt, dtype=np.float64)
        phi = x_v[..., 2]
        rates = body_to_world(phi, self.twist(u))
        F_x = np.broadcast_to(np.eye(3), rates.shape[:-1] + (3, 3)).copy()
        F_x[..., 0, 2] = -T * rates[..., 1]
        F_x[..., 1, 2] = T * rates[..., 0]
        F_u = body_to_world(phi[..., None], self.twist_jacobian(u).swapaxes(-1, -2)).swapaxes(-1, -2)
        return F_x, T[..., None, None] * F_u


@dataclass(frozen=True)
class UnicycleModel(MotionModel):
    """Unicycle (differential drive) with input ``u = (v [m/s], ω [rad/s])``: ``ξ = [v, 0, ω]``."""

    input_names = ("speed", "yaw_rate")

    def twist(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        return np.stack([u[..., 0], np.zeros_like(u[..., 0]), u[..., 1]], axis=-1)

    def twist_jacobian(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        J = np.zeros(u.shape[:-1] + (3, 2))
        J[..., 0, 0] = 1.0
        J[..., 2, 1] = 1.0
        return J


@dataclass(frozen=True, kw_only=True)
class CarLikeModel(MotionModel):
    """Kinematic car (Guivant–Nebot), SPEC §5.1 / thesis (3.44)–(3.46); input ``u = (v_e [m/s], α [rad])``.

    The tracked point (the laser) sits ``laser_forward`` ahead of and ``laser_left`` to the left
    of the rear-axle centre. ``v_e`` is the encoder speed, measured ``encoder_offset`` to the left
    of the centreline (``0`` means the rear-axle-centre speed ``V`` is measured directly).

    Parameters
    ----------
    wheelbase : float
        ``L_w`` [m], front to rear axle.
    laser_forward : float
        ``a`` [m], ahead of the rear axle.
    laser_left : float
        ``b`` [m], left of the centreline.
    encoder_offset : float
        ``H`` [m], lateral offset of the encoder wheel; must satisfy ``|H| < L_w``.
    max_steer : float
        Largest accepted ``|α|`` [rad], < π/2 and such that ``1 − (H/L_w) tan α > 0``.
    """

    wheelbase: float
    laser_forward: float = 0.0
    laser_left: float = 0.0
    encoder_offset: float = 0.0
    max_steer: float = math.radians(60.0)

    input_names = ("encoder_speed", "steering")

    def __post_init__(self) -> None:
        check_positive("wheelbase", self.wheelbase)
        check_number("laser_forward", self.laser_forward)
        check_number("laser_left", self.laser_left)
        check_number("encoder_offset", self.encoder_offset)
        if abs(self.encoder_offset) >= self.wheelbase:
            raise ValueError(f"encoder_offset must satisfy |H| < wheelbase, got {self.encoder_offset}")
        if not 0.0 < self.max_steer < math.pi / 2:
            raise ValueError(f"max_steer must lie in (0, pi/2), got {self.max_steer}")
        if abs(self.encoder_offset) * math.tan(self.max_steer) >= self.wheelbase:
            raise ValueError("max_steer too large for encoder_offset: 1 - (H/L) tan(max_steer) must stay > 0")

    def laser_pose(self, axle_pose: np.ndarray) -> np.ndarray:
        """Pose (..., 3) of the tracked point, ``a`` ahead and ``b`` left of a rear-axle-centre pose (..., 3)."""
        axle_pose = np.asarray(axle_pose, dtype=np.float64)
        return axle_pose + self._laser_offset(axle_pose[..., 2])

    def axle_pose(self, laser_pose: np.ndarray) -> np.ndarray:
        """Rear-axle-centre pose (..., 3) of a tracked-point pose (..., 3), SPEC §5.6 (the formation centre)."""
        laser_pose = np.asarray(laser_pose, dtype=np.float64)
        return laser_pose - self._laser_offset(laser_pose[..., 2])

    def _laser_offset(self, heading: np.ndarray) -> np.ndarray:
        """World-frame offset (..., 3) from the rear-axle centre to the laser at ``heading``."""
        body = np.broadcast_to([self.laser_forward, self.laser_left, 0.0], np.shape(heading) + (3,))
        return body_to_world(heading, body)

    def check_input(self, u: np.ndarray) -> None:
        super().check_input(u)
        if np.any(np.abs(u[..., 1]) > self.max_steer):
            raise ValueError(f"steering must satisfy |alpha| <= max_steer = {self.max_steer:.4f} rad")

    def axle_speed(self, u: np.ndarray) -> np.ndarray:
        """Rear-axle-centre speed ``V = v_e/(1 − (H/L_w) tan α)`` of inputs (..., 2) [m/s], SPEC §5.1."""
        return self._speed(np.asarray(u, dtype=np.float64))[0]

    def _speed(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rear-axle-centre speed ``V = v_e/(1 − (H/L_w) tan α)`` and its partials, SPEC §5.1."""
        L, H = self.wheelbase, self.encoder_offset
        v_e, alpha = u[..., 0], u[..., 1]
        t = np.tan(alpha)
        den = L - H * t
        V = v_e * L / den
        dV_dve = L / den
        dV_dalpha = H * L * v_e / (den**2 * np.cos(alpha) ** 2)
        return V, dV_dve, dV_dalpha

    def twist(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        L, a, b = self.wheelbase, self.laser_forward, self.laser_left
        V, _, _ = self._speed(u)
        omega = V * np.tan(u[..., 1]) / L
        # velocity of P_axle + a e_φ + b e_⊥ under (3.44): V e_φ + ω × (a e_φ + b e_⊥)
        return np.stack([V - b * omega, a * omega, omega], axis=-1)

    def twist_jacobian(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        L, a, b = self.wheelbase, self.laser_forward, self.laser_left
        alpha = u[..., 1]
        V, dV_dve, dV_dalpha = self._speed(u)
        t = np.tan(alpha)
        dw_dve = dV_dve * t / L
        dw_dalpha = (dV_dalpha * t + V / np.cos(alpha) ** 2) / L
        dw = np.stack([dw_dve, dw_dalpha], axis=-1)
        dV = np.stack([dV_dve, dV_dalpha], axis=-1)
        return np.stack([dV - b * dw, a * dw, dw], axis=-2)


def _range_bearing(x_v: np.ndarray, m: np.ndarray, bearing_offset: float) -> tuple[np.ndarray, ...]:
    """``Δx, Δy, q = ρ², ρ, β`` of landmarks ``m`` (..., 2) seen from ``x_v`` (..., 3), SPEC §5.2."""
    x_v = np.asarray(x_v, dtype=np.float64)
    d = np.asarray(m, dtype=np.float64) - x_v[..., :2]
    dx, dy = d[..., 0], d[..., 1]
    q = dx * dx + dy * dy
    # SPEC erratum 18: atan2 of Δ = m − x (thesis prints the ratio (y_L − y_i)/(x_L − x_i)).
    beta = wrap_angle(np.arctan2(dy, dx) - x_v[..., 2] + bearing_offset)
    return dx, dy, q, np.sqrt(q), beta


def observe(x_v: np.ndarray, m: np.ndarray, bearing_offset: float = 0.0) -> np.ndarray:
    """Range–bearing observation model, SPEC §5.2 / thesis (3.47) corrected.

    Parameters
    ----------
    x_v : ndarray, shape (..., 3)
        Sensor pose ``[x [m], y [m], φ [rad]]``.
    m : ndarray, shape (..., 2)
        Landmark positions [m].
    bearing_offset : float
        ``β0`` [rad]: 0 for the simulation convention, π/2 for a raw 0…π scanner.

    Returns
    -------
    ndarray, shape (..., 2)
        ``(ρ [m], β [rad])`` with β wrapped to (−π, π].
    """
    _, _, _, rho, beta = _range_bearing(x_v, m, bearing_offset)
    return np.stack([rho, beta], axis=-1)


def observation_jacobians(x_v: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`observe`, SPEC §5.2: ``H_v`` (..., 2, 3) and ``H_m`` (..., 2, 2).

    ``H_v = [[−Δx/ρ, −Δy/ρ, 0], [Δy/q, −Δx/q, −1]]`` and ``H_m = −H_v[:, :2]``, with ``q = ρ²``.
    """
    _, H = observe_with_jacobian(x_v, m)
    return H[..., :3], H[..., 3:]


def observe_with_jacobian(
    x_v: np.ndarray, m: np.ndarray, bearing_offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`observe` and the stacked Jacobian ``H = [H_v, H_m]`` (..., 2, 5) in one pass, SPEC §5.2."""
    dx, dy, q, rho, beta = _range_bearing(x_v, m, bearing_offset)
    H = np.zeros(dx.shape + (2, 5))
    H[..., 0, 3] = dx / rho
    H[..., 0, 4] = dy / rho
    H[..., 1, 3] = -dy / q
    H[..., 1, 4] = dx / q
    H[..., :, :2] = -H[..., :, 3:]
    H[..., 1, 2] = -1.0
    return np.stack([rho, beta], axis=-1), H


def inverse_observe(x_v: np.ndarray, z: np.ndarray, bearing_offset: float = 0.0) -> np.ndarray:
    """Landmark initialisation ``g(x_v, z)``, SPEC §5.3: ``[x + ρ cos(φ + β − β0), y + ρ sin(·)]`` [m]."""
    x_v = np.asarray(x_v, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    ang = x_v[..., 2] + z[..., 1] - bearing_offset
    return np.stack([x_v[..., 0] + z[..., 0] * np.cos(ang), x_v[..., 1] + z[..., 0] * np.sin(ang)], axis=-1)


def inverse_observation_jacobians(
    x_v: np.ndarray, z: np.ndarray, bearing_offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`inverse_observe`, SPEC §5.3: ``G_v`` (..., 2, 3) and ``G_z`` (..., 2, 2)."""
    x_v = np.asarray(x_v, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    ang = x_v[..., 2] + z[..., 1] - bearing_offset
    c, s, rho = np.cos(ang), np.sin(ang), z[..., 0]
    G_v = np.zeros(ang.shape + (2, 3))
    G_v[..., 0, 0] = 1.0
    G_v[..., 1, 1] = 1.0
    G_v[..., 0, 2] = -rho * s
    G_v[..., 1, 2] = rho * c
    G_z = np.stack([np.stack([c, -rho * s], axis=-1), np.stack([s, rho * c], axis=-1)], axis=-2)
    return G_v, G_z
