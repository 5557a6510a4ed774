"""Many-step EKF prediction of the vehicle block, SPEC §5.1 / thesis (3.46), in closed form.

For a motion model whose body twist depends on the input only (:class:`~fleet_env.slam.models.MotionModel`),
the state Jacobian of one Euler step is ``F_k = I + w_k e_φᵀ`` with ``w_k = [−Δy_k, Δx_k, 0]``.
Such matrices compose by adding the ``w``: ``F_j ⋯ F_{k+1} = I + W(p_j − p_k) e_φᵀ`` with
``W(d) = [−d_y, d_x, 0]`` and ``p`` the position of the tracked point. Hence

* the vehicle–map cross-covariance after any number of steps is ``P_vm ← (I + W(p_j − p_0) e_φᵀ) P_vm``:
  the filter needs only the accumulated displacement, applied once before the next update;
* the vehicle covariance ``P_vv,j = Σ_k A_jk M_k A_jkᵀ`` (``M_0 = P_vv,0``,
  ``M_k = F_u,k Q F_u,kᵀ + Q_f T_k``, ``A_jk = I + W(p_j − p_k) e_φᵀ``) is a sum of cumulative sums,
  so a block of steps is predicted with array operations and no Python loop per step.

This is algebraically identical to iterating ``P ← F_x P F_xᵀ + F_u Q F_uᵀ + Q_f`` (SPEC §5.1); the
tests compare it with that loop.
"""

from __future__ import annotations

import numpy as np

from fleet_env.slam.models import MotionModel, body_to_world, wrap_angle

__all__ = ["predict_block"]

#: Steps per closed-form chunk; positions are re-centred per chunk to keep the sums well conditioned.
CHUNK = 64


def _propagate_covariance(P0: np.ndarray, p: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Vehicle covariances (n, 3, 3) after each of n steps, from ``P0`` (3, 3), positions ``p`` (n+1, 2) and ``M`` (n, 3, 3).

    ``p[0]`` is the start position and ``M[k-1]`` the noise injected at step k.
    """
    p = p - p[0]
    M_all = np.concatenate([P0[None], M], axis=0)  # (n+1, 3, 3): k = 0 carries the prior
    m3 = M_all[:, :, 2]  # (n+1, 3) third columns
    c = M_all[:, 2, 2]  # (n+1,)
    S_M = np.cumsum(M_all, axis=0)[1:]
    S_m3 = np.cumsum(m3, axis=0)[1:]
    S_pm3 = np.cumsum(p[:, :, None] * m3[:, None, :], axis=0)[1:]  # (n, 2, 3)
    S_c = np.cumsum(c)[1:]
    S_pc = np.cumsum(c[:, None] * p, axis=0)[1:]  # (n, 2)
    S_ppc = np.cumsum(c[:, None, None] * p[:, :, None] * p[:, None, :], axis=0)[1:]  # (n, 2, 2)
    pj = p[1:]
    X = pj[:, :, None] * S_m3[:, None, :] - S_pm3  # Σ_k (p_j − p_k) m3_kᵀ, (n, 2, 3)
    Y = (
        S_c[:, None, None] * pj[:, :, None] * pj[:, None, :]
        - pj[:, :, None] * S_pc[:, None, :]
        - S_pc[:, :, None] * pj[:, None, :]
        + S_ppc
    )  # Σ_k c_k (p_j − p_k)(p_j − p_k)ᵀ, (n, 2, 2)
    JX = np.zeros_like(S_M)
    JX[:, 0, :] = -X[:, 1, :]
    JX[:, 1, :] = X[:, 0, :]
    JYJ = np.zeros_like(S_M)
    JYJ[:, 0, 0] = Y[:, 1, 1]
    JYJ[:, 0, 1] = -Y[:, 1, 0]
    JYJ[:, 1, 0] = -Y[:, 0, 1]
    JYJ[:, 1, 1] = Y[:, 0, 0]
    P = S_M + JX + JX.transpose(0, 2, 1) + JYJ
    return 0.5 * (P + P.transpose(0, 2, 1))


def predict_block(
    model: MotionModel,
    x_v: np.ndarray,
    P_vv: np.ndarray,
    u: np.ndarray,
    dt: np.ndarray,
    Q: np.ndarray,
    Q_f: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predict the vehicle mean and covariance over n steps, SPEC §5.1 (thesis (3.46) corrected).

    Parameters
    ----------
    model : MotionModel
        Process model.
    x_v : ndarray, shape (3,)
        Start state ``[x [m], y [m], φ [rad]]``.
    P_vv : ndarray, shape (3, 3)
        Start vehicle covariance.
    u : ndarray, shape (n, 2)
        Measured inputs, ``u[k]`` held over step k.
    dt : ndarray, shape (n,)
        Step lengths ``T_k`` [s], >= 0.
    Q : ndarray, shape (2, 2)
        Covariance of one input sample ``Q_u`` (SPEC §5.1).
    Q_f : ndarray, shape (3, 3), optional
        Additive model error per second; step k adds ``Q_f T_k``.

    Returns
    -------
    poses : ndarray, shape (n, 3)
        State after each step, heading wrapped.
    covs : ndarray, shape (n, 3, 3)
        Vehicle covariance after each step.
    displacement : ndarray, shape (2,)
        ``p_n − p_0`` [m], the argument of the cross-covariance transform ``I + W(·) e_φᵀ``.
    """
    n = u.shape[0]
    xi = model.twist(u)  # (n, 3)
    J = model.twist_jacobian(u)  # (n, 3, 2)
    phi = x_v[2] + np.concatenate([[0.0], np.cumsum(dt * xi[:, 2])])  # unwrapped, (n+1,)
    delta = dt[:, None] * body_to_world(phi[:-1], xi)
    xy = x_v[:2] + np.concatenate([np.zeros((1, 2)), np.cumsum(delta[:, :2], axis=0)])  # (n+1, 2)
    F_u = dt[:, None, None] * body_to_world(phi[:-1, None], J.swapaxes(1, 2)).swapaxes(1, 2)
    M = F_u @ Q @ F_u.transpose(0, 2, 1)
    if Q_f is not None:
        M = M + dt[:, None, None] * Q_f
    covs = np.empty((n, 3, 3))
    start, P_start = 0, P_vv
    while start < n:
        stop = min(start + CHUNK, n)
        covs[start:stop] = _propagate_covariance(P_start, xy[start : stop + 1], M[start:stop])
        P_start = covs[stop - 1]
        start = stop
    poses = np.column_stack([xy[1:], wrap_angle(phi[1:])])
    return poses, covs, xy[-1] - xy[0]
