"""C2's per-step law in one compiled pass over (B, N) followers [BEYOND THESIS: speed, issue 15].

:func:`c2_step` is the plain-task step of
:class:`~fleet_env.control.policies.neural_adaptive.NeuralAdaptivePolicy` (no slot block, no
leader-link age; the ``"hybrid"`` and ``"closed"`` variants) written out per follower: the
virtual agent's start at the robot, the local potential gradient (SPEC §3.1), the reference
model (SPEC §6.4), ``nu_r``, ``nu_r_dot``, ``r_nu`` (SPEC §6.2), the network and the wheel
torques, the e-modification tuning (SPEC §6.3, forward Euler) and the reference model's
semi-implicit Euler step, updating the state arrays in place. It is a twin of the numpy
functions of :mod:`fleet_env.control.neural`, :mod:`~fleet_env.control.reference`,
:mod:`~fleet_env.control.potential` and :mod:`~fleet_env.control.filter`, which stay the
reference: ``tests/test_c2_compiled.py`` checks the two agree (to ~1e-12) over whole
episodes, weights included.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fleet_env.config import RobotParams
from fleet_env.control.neural import NeuralGains, leakage_caps
from fleet_env.control.reference import ReferenceGains

#: variants of the reference model the compiled pass covers
COMPILED_VARIANTS = ("hybrid", "closed")
#: the step's diagnostics (B, N, 2) in this order, as ``NeuralAdaptivePolicy.diagnostics``
#: names them (the weight norms are the state's, computed when asked for)
DIAGNOSTICS = ("tracking_error", "filtered_error")
_EPS = 1e-9   # that of fleet_env.control.potential


def c2_coefficients(reference: ReferenceGains, neural: NeuralGains, robot: RobotParams,
                    control_dt: float, radius: float, side: float) -> np.ndarray:
    """The constants of :func:`c2_step`, a float64 vector (the order its kernel reads)."""
    if reference.variant not in COMPILED_VARIANTS:
        raise ValueError(f"the compiled C2 law covers the variants {COMPILED_VARIANTS}, not "
                         f"{reference.variant!r}")
    return np.array([control_dt, robot.offset, neural.error_slope, neural.error_gain[0],
                     neural.error_gain[1], robot.wheel_radius, robot.half_axle,
                     neural.output_rate, neural.hidden_rate, neural.e_modification,
                     reference.center_gain, reference.agent_gain, side, reference.damping,
                     reference.mass, float(reference.feedforward), float(neural.learning),
                     float(reference.variant == "closed"), radius,
                     float(np.float32(radius)),
                     *leakage_caps(control_dt, neural.output_rate, neural.hidden_rate,
                                   neural.e_modification)], dtype=np.float64)


def c2_step(obs: np.ndarray, n_neighbors: int, coefficients: np.ndarray,
            reference_position: np.ndarray, reference_velocity: np.ndarray, W: np.ndarray,
            V: np.ndarray, started: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One C2 step on plain-task observations ``obs`` (B, N, D) float64 (the layout of
    :class:`~fleet_env.tasks.ObservationLayout` with ``n_neighbors``): the wheel torques
    (B, N, 2) [N m] (zero for absent followers), the presence mask (B, N) and the diagnostics
    (B, N, 2) (:data:`DIAGNOSTICS`), advancing the state arrays ``reference_position``,
    ``reference_velocity`` (B, N, 2), ``W`` (B, N, N_h + 1, 2), ``V`` (B, N, 7, N_h) and
    ``started`` (B, N) in place.

    It reads what ``ObservationLayout.unpack`` and ``fleet_env.control.is_present`` give the
    numpy law: the heading ``arctan2(sin, cos)``, presence ``cos^2 + sin^2 > 0.25``, the
    neighbour mask ``> 0.5`` and the observed radius (:func:`fleet_env.control.observed_radius`).
    """
    torques = np.empty(obs.shape[:2] + (2,))
    present = np.empty(obs.shape[:2], dtype=np.bool_)
    diagnostics = np.empty(obs.shape[:2] + (2,))
    # numpy's arctan2, as the numpy law's (libm's atan2 may differ in the last bit, which the
    # weights' adaptation then carries to ~1e-12 over an episode)
    theta = np.arctan2(obs[..., 3], obs[..., 2])
    _c2_pass(obs, theta, n_neighbors, coefficients, reference_position, reference_velocity, W, V,
             started, torques, present, diagnostics)
    return torques, present, diagnostics


@numba.njit(cache=True, error_model="numpy")
def _c2_pass(obs, heading, n_neighbors, k, p_d, v_d, W, V, started, out, present,
             diagnostics):   # pragma: no cover (compiled)
    """The compiled pass of :func:`c2_step` (``k`` from :func:`c2_coefficients`)."""
    dt, d, slope_e, kr_v, kr_w = k[0], k[1], k[2], k[3], k[4]
    rw, half_axle, rate_w, rate_v, kappa = k[5], k[6], k[7], k[8], k[9]
    kc, ka, side, damping, mass = k[10], k[11], k[12], k[13], k[14]
    feedforward, learning, closed, nominal, nominal32 = k[15] > 0.5, k[16] > 0.5, k[17] > 0.5, \
        k[18], k[19]
    cap_w, cap_v = k[20], k[21]
    hidden = V.shape[3]
    x = np.empty(7)
    z = np.empty(hidden)
    sigma = np.empty(hidden)
    back = np.empty(hidden)
    mask_at, radius_at = 10 + 2 * n_neighbors, 10 + 3 * n_neighbors
    for b in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            o = obs[b, i]
            live = o[2] * o[2] + o[3] * o[3] > 0.25
            present[b, i] = live
            started[b, i] = started[b, i] and live
            c, s = math.cos(heading[b, i]), math.sin(heading[b, i])
            px, py, v, w = o[0], o[1], o[4], o[5]
            lvx, lvy, lax, lay = o[6], o[7], o[8], o[9]
            jx, jy = c * v - d * s * w, s * v + d * c * w          # J(theta) nu
            if live and not started[b, i]:   # the virtual agent starts at the robot
                p_d[b, i, 0], p_d[b, i, 1] = px, py
                v_d[b, i, 0], v_d[b, i, 1] = jx - lvx, jy - lvy
                started[b, i] = True
            ex, ey = p_d[b, i, 0] - px, p_d[b, i, 1] - py          # e = p_d - p
            # grad_{p_i} U (SPEC §3.1) at the variant's points
            if closed:
                qx, qy, ox, oy = px, py, 0.0, 0.0
            else:
                qx, qy, ox, oy = p_d[b, i, 0], p_d[b, i, 1], ex, ey
            radius = o[radius_at]
            if radius == nominal32:
                radius = nominal
            d_c = math.sqrt(qx * qx + qy * qy)
            scale = kc * (d_c - radius) / max(d_c, _EPS)
            sum_x = sum_y = 0.0
            for j in range(n_neighbors):
                nx, ny = o[10 + 2 * j] - ox, o[11 + 2 * j] - oy
                dist = math.sqrt(nx * nx + ny * ny)
                gap = dist - side if o[mask_at + j] > 0.5 and dist < side else 0.0
                pair = -(ka * gap / max(dist, _EPS))
                sum_x += pair * nx
                sum_y += pair * ny
            gx, gy = scale * qx + sum_x, scale * qy + sum_y
            # reference model (SPEC §6.4)
            rvx, rvy = v_d[b, i, 0], v_d[b, i, 1]
            if feedforward:
                acc_x = -(gx + damping * rvx) / mass
                acc_y = -(gy + damping * rvy) / mass
            else:
                acc_x = -(gx + damping * (rvx + lvx)) / mass - lax
                acc_y = -(gy + damping * (rvy + lvy)) / mass - lay
            dvx, dvy = rvx + lvx, rvy + lvy
            dax, day = acc_x + lax, acc_y + lay
            # nu_r, nu_r_dot, r_nu (SPEC §6.2)
            tx, ty = dvx + slope_e * ex, dvy + slope_e * ey
            nr_v, nr_w = c * tx + s * ty, (c * ty - s * tx) / d
            ax_, ay_ = dax + slope_e * (dvx - jx), day + slope_e * (dvy - jy)
            nrd_v = w * (c * ty - s * tx) + (c * ax_ + s * ay_)
            nrd_w = w * (-(c * tx + s * ty) / d) + (c * ay_ - s * ax_) / d
            r_v, r_w = nr_v - v, nr_w - w
            x[0], x[1], x[2], x[3], x[4], x[5], x[6] = 1.0, nr_v, nr_w, nrd_v, nrd_w, v, w
            # f_hat = W^T sigma_bar(V^T x)
            Vi, Wi = V[b, i], W[b, i]
            z[:] = 0.0
            for m in range(7):
                for h in range(hidden):
                    z[h] += Vi[m, h] * x[m]
            f_v, f_w = Wi[0, 0], Wi[0, 1]
            for h in range(hidden):
                sigma[h] = 1.0 / (1.0 + math.exp(-z[h]))
                f_v += Wi[1 + h, 0] * sigma[h]
                f_w += Wi[1 + h, 1] * sigma[h]
            force, moment = f_v + kr_v * r_v, f_w + kr_w * r_w
            if live:   # absent followers get zero torques (the env ignores them)
                out[b, i, 0] = 0.5 * rw * (force + moment / half_axle)
                out[b, i, 1] = 0.5 * rw * (force - moment / half_axle)
            else:
                out[b, i, 0] = out[b, i, 1] = 0.0
            r_norm = math.sqrt(r_v * r_v + r_w * r_w)
            if learning and live:   # e-modification tuning, forward Euler (SPEC §6.3)
                decay_w = kappa * min(r_norm, cap_w)    # the capped leakage (neural.py)
                decay_v = kappa * min(r_norm, cap_v)
                for h in range(hidden):   # the rates use W before its update
                    slope = sigma[h] * (1.0 - sigma[h])
                    back[h] = slope * (Wi[1 + h, 0] * r_v + Wi[1 + h, 1] * r_w)
                    a = sigma[h] - slope * z[h]
                    Wi[1 + h, 0] += dt * (rate_w * (a * r_v - decay_w * Wi[1 + h, 0]))
                    Wi[1 + h, 1] += dt * (rate_w * (a * r_w - decay_w * Wi[1 + h, 1]))
                Wi[0, 0] += dt * (rate_w * (r_v - decay_w * Wi[0, 0]))
                Wi[0, 1] += dt * (rate_w * (r_w - decay_w * Wi[0, 1]))
                for m in range(7):
                    for h in range(hidden):
                        Vi[m, h] += dt * (rate_v * (x[m] * back[h] - decay_v * Vi[m, h]))
            if live:   # semi-implicit Euler of the reference model (SPEC §6.4)
                v_d[b, i, 0] += dt * acc_x
                v_d[b, i, 1] += dt * acc_y
                p_d[b, i, 0] += dt * v_d[b, i, 0]
                p_d[b, i, 1] += dt * v_d[b, i, 1]
            diagnostics[b, i, 0] = math.sqrt(ex * ex + ey * ey)
            diagnostics[b, i, 1] = r_norm
