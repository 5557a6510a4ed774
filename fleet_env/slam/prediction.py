"""Many-step EKF prediction of the vehicle block (odometry pre-integration), SPEC §5.1 / thesis (3.46).

For a motion model whose body twist depends on the input only (:class:`~fleet_env.slam.models.MotionModel`),
the state Jacobian of one Euler step is ``F_k = I + w_k e_φᵀ`` with ``w_k = [−Δy_k, Δx_k, 0]``.
Such matrices compose by adding the ``w``: ``F_j ⋯ F_{k+1} = I + W(p_j − p_k) e_φᵀ`` with
``W(d) = [−d_y, d_x, 0]`` and ``p`` the position of the tracked point. Hence

* the vehicle–map cross-covariance after any number of steps is ``P_vm ← (I + W(p_j − p_0) e_φᵀ) P_vm``:
  the filter needs only the accumulated displacement, applied once before the next update;
* the vehicle covariance ``P_vv,j = A_j0 P_vv,0 A_j0ᵀ + Σ_k A_jk M_k A_jkᵀ`` (``A_jk = I + W(p_j − p_k) e_φᵀ``,
  ``M_k = F_u,k Q F_u,kᵀ + R₃ Q_f R₃ᵀ T_k``) is a sum of cumulative sums;
* both the motion and the noise sum, expressed in the frame of the pose at the start of the
  block, do not depend on that pose (``W(R d) = R₃ W(d)``, ``R₃ e_φ = e_φ``). A block of
  odometry is therefore *pre-integrated* once, vectorised over all its steps and over many
  blocks (:func:`preintegrate`), and applied to the current estimate in O(1) (:func:`apply_increment`).

This is algebraically identical to iterating ``P ← F_x P F_xᵀ + F_u Q F_uᵀ + Q_f`` (SPEC §5.1); the
tests compare it with that loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.geometry import wrap_angle
from fleet_env.slam.models import MotionModel, body_to_world

__all__ = ["OdometryIncrement", "apply_increment", "predict_steps", "preintegrate"]

#: Steps per closed-form chunk of :func:`preintegrate_steps`, which keeps the sums well conditioned.
CHUNK = 64


@dataclass(frozen=True)
class OdometryIncrement:
    """Pre-integrated odometry: motion and noise of n steps, relative to the start pose.

    Attributes
    ----------
    poses : ndarray, shape (..., n, 3)
        Pose after each step in the frame of the start pose (start = ``[0, 0, 0]``), heading unwrapped.
    covs : ndarray, shape (..., n, 3, 3)
        Covariance accumulated by the odometry noise alone, in the same frame.
    """

    poses: np.ndarray
    covs: np.ndarray

    def __getitem__(self, index: int | slice) -> "OdometryIncrement":
        """Select along the leading (block) dimensions."""
        return OdometryIncrement(self.poses[index], self.covs[index])


def _sandwich_e3(P: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``A P Aᵀ`` for ``A = I + w e_φᵀ`` with ``w = [w_x, w_y, 0]``: ``P + w p₃ᵀ + p₃ wᵀ + P₃₃ w wᵀ``.

    ``P`` (..., 3, 3) and ``w`` (..., 3) broadcast.
    """
    p3 = P[..., :, 2]
    return (
        P
        + w[..., :, None] * p3[..., None, :]
        + p3[..., :, None] * w[..., None, :]
        + P[..., 2, 2, None, None] * w[..., :, None] * w[..., None, :]
    )


def _noise_sum(p: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``Σ_{k≤j} A_jk M_k A_jkᵀ`` for every j, by cumulative sums; ``p`` (..., n, 2) positions after each step, ``M`` (..., n, 3, 3).

    Expanding ``A_jk M_k A_jkᵀ`` with ``w = J (p_j − p_k)``, ``J = [[0, −1], [1, 0], [0, 0]]``, gives
    ``Σ M_k + J X_j + (J X_j)ᵀ + J Y_j Jᵀ`` with ``X_j = Σ (p_j − p_k) m₃,kᵀ`` and
    ``Y_j = Σ M₃₃,k (p_j − p_k)(p_j − p_k)ᵀ``, each a combination of cumulative sums.
    """
    m3 = M[..., :, 2]  # (..., n, 3)
    c = M[..., 2, 2]  # (..., n)
    S_M = np.cumsum(M, axis=-3)
    S_m3 = np.cumsum(m3, axis=-2)
    S_pm3 = np.cumsum(p[..., :, None] * m3[..., None, :], axis=-3)  # (..., n, 2, 3)
    S_c = np.cumsum(c, axis=-1)
    S_pc = np.cumsum(c[..., None] * p, axis=-2)
    S_ppc = np.cumsum(c[..., None, None] * p[..., :, None] * p[..., None, :], axis=-3)
    X = p[..., :, None] * S_m3[..., None, :] - S_pm3
    Y = (
        S_c[..., None, None] * p[..., :, None] * p[..., None, :]
        - p[..., :, None] * S_pc[..., None, :]
        - S_pc[..., :, None] * p[..., None, :]
        + S_ppc
    )
    JX = np.zeros_like(S_M)
    JX[..., 0, :] = -X[..., 1, :]
    JX[..., 1, :] = X[..., 0, :]
    JYJ = np.zeros_like(S_M)
    JYJ[..., 0, 0] = Y[..., 1, 1]
    JYJ[..., 0, 1] = -Y[..., 1, 0]
    JYJ[..., 1, 0] = -Y[..., 0, 1]
    JYJ[..., 1, 1] = Y[..., 0, 0]
    P = S_M + JX + JX.swapaxes(-1, -2) + JYJ
    return 0.5 * (P + P.swapaxes(-1, -2))


def preintegrate(
    model: MotionModel, u: np.ndarray, dt: np.ndarray, Q: np.ndarray, Q_f: np.ndarray | None = None
) -> OdometryIncrement:
    """Pre-integrate blocks of odometry steps, SPEC §5.1 (Euler model (3.46) corrected), vectorised.

    Parameters
    ----------
    model : MotionModel
        Process model.
    u : ndarray, shape (..., n, 2)
        Inputs, ``u[..., k, :]`` held over step k.
    dt : ndarray, shape (..., n)
        Step lengths ``T_k`` [s], >= 0 (``T_k = 0`` is a no-op, useful to pad blocks).
    Q : ndarray, shape (2, 2)
        Covariance of one input sample ``Q_u``.
    Q_f : ndarray, shape (3, 3), optional
        Additive model error per second in the vehicle frame (forward, left, heading).

    Returns
    -------
    OdometryIncrement
        With leading dimensions ``...``; apply it with :func:`apply_increment`.
    """
    xi = model.twist(u)  # (..., n, 3)
    J = model.twist_jacobian(u)  # (..., n, 3, 2)
    zero = np.zeros(u.shape[:-2] + (1,))
    phi = np.concatenate([zero, np.cumsum(dt * xi[..., 2], axis=-1)], axis=-1)  # (..., n+1), start 0
    delta = dt[..., None] * body_to_world(phi[..., :-1], xi)
    xy = np.cumsum(delta[..., :2], axis=-2)  # (..., n, 2)
    F_u = dt[..., None, None] * body_to_world(phi[..., :-1, None], J.swapaxes(-1, -2)).swapaxes(-1, -2)
    M = F_u @ Q @ F_u.swapaxes(-1, -2)
    if Q_f is not None:
        c, s = np.cos(phi[..., :-1]), np.sin(phi[..., :-1])
        R3 = np.zeros(phi.shape[:-1] + (phi.shape[-1] - 1, 3, 3))
        R3[..., 0, 0], R3[..., 0, 1], R3[..., 1, 0], R3[..., 1, 1], R3[..., 2, 2] = c, -s, s, c, 1.0
        M = M + dt[..., None, None] * (R3 @ Q_f @ R3.swapaxes(-1, -2))
    poses = np.concatenate([xy, phi[..., 1:, None]], axis=-1)
    return OdometryIncrement(poses, _noise_sum(xy, M))


def apply_increment(
    x_v: np.ndarray, P_vv: np.ndarray, inc: OdometryIncrement
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply one pre-integrated block (no leading dimensions) to a pose estimate, SPEC §5.1.

    Parameters
    ----------
    x_v : ndarray, shape (3,)
        Start state ``[x [m], y [m], φ [rad]]``.
    P_vv : ndarray, shape (3, 3)
        Start vehicle covariance.
    inc : OdometryIncrement
        With ``poses`` (n, 3) and ``covs`` (n, 3, 3).

    Returns
    -------
    poses : ndarray, shape (n, 3)
        State after each step, heading wrapped.
    covs : ndarray, shape (n, 3, 3)
        Vehicle covariance after each step.
    displacement : ndarray, shape (2,)
        ``p_n − p_0`` [m], the argument of the cross-covariance transform ``I + W(·) e_φᵀ``.
    """
    c, s = np.cos(x_v[2]), np.sin(x_v[2])
    R3 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    d = inc.poses[:, :2] @ R3[:2, :2].T  # p_j − p_0 in the world frame, (n, 2)
    w = np.column_stack([-d[:, 1], d[:, 0], np.zeros(d.shape[0])])
    covs = _sandwich_e3(P_vv, w) + R3 @ inc.covs @ R3.T
    covs = 0.5 * (covs + covs.swapaxes(1, 2))
    poses = np.column_stack([x_v[:2] + d, wrap_angle(x_v[2] + inc.poses[:, 2])])
    return poses, covs, d[-1]


def predict_steps(
    model: MotionModel,
    x_v: np.ndarray,
    P_vv: np.ndarray,
    u: np.ndarray,
    dt: np.ndarray,
    Q: np.ndarray,
    Q_f: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predict n steps from ``(x_v, P_vv)``: :func:`preintegrate` in chunks of :data:`CHUNK`, then apply.

    ``u`` (n, 2), ``dt`` (n,); returns ``poses`` (n, 3), ``covs`` (n, 3, 3) and the displacement (2,)
    as :func:`apply_increment`.
    """
    n = u.shape[0]
    n_chunks = -(-n // CHUNK)
    size = -(-n // n_chunks)
    pad = n_chunks * size - n  # padded steps have T = 0: no motion, no noise
    u_pad = np.concatenate([u, np.zeros((pad, 2))]).reshape(n_chunks, size, 2)
    dt_pad = np.concatenate([dt, np.zeros(pad)]).reshape(n_chunks, size)
    inc = preintegrate(model, u_pad, dt_pad, Q, Q_f)
    poses = np.empty((n_chunks, size, 3))
    covs = np.empty((n_chunks, size, 3, 3))
    displacement = np.zeros(2)
    for b in range(n_chunks):  # one O(1) application per chunk of CHUNK steps
        poses[b], covs[b], d = apply_increment(x_v, P_vv, inc[b])
        x_v, P_vv = poses[b, -1], covs[b, -1]
        displacement += d
    return poses.reshape(-1, 3)[:n], covs.reshape(-1, 3, 3)[:n], displacement
