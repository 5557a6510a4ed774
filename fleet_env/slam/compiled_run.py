"""A whole simulated EKF-SLAM episode in one compiled loop, SPEC §5.6 (``run_simulated_slam``).

The noise is drawn by the caller with numpy before the loop (initial error, odometry, scans:
the random stream of the numpy path, unchanged), the odometry between scans is pre-integrated
with :func:`fleet_env.slam.prediction.preintegrate`, and :func:`run_episode` then alternates
:func:`~fleet_env.slam.compiled.apply_increment` and :func:`~fleet_env.slam.compiled.update`
(numba, ``cache=True``, callable from other njit code).

``run_episode(model, x0, P0, Q, R, sensor, gates, known, blk_poses (S, L, 3), blk_covs (S, L, 3, 3),
tail_u (r, 2), dt, z (M, 2), ids (M,), offsets (S + 1,), capacity)``
    Scan s is rows ``offsets[s]:offsets[s + 1]`` of ``z`` / ``ids`` and is processed after block
    s; ``tail_u`` are the odometry steps after the last scan. Returns ``(code, where, poses
    (T + 1, 3), covs (T + 1, 3, 3), n_landmarks (T + 1,), status (M,), landmark_id (M,), nis
    (M,), n_nis, x, lm, meta)`` with T = S·L + r, ``code`` as
    :func:`~fleet_env.slam.compiled.update`
    (or :data:`BAD_PREDICTION`) and ``where`` the scan (or step) at fault.
"""

from __future__ import annotations

import numba
import numpy as np

from fleet_env.slam import compiled as core

__all__ = ["BAD_PREDICTION", "run_episode"]

#: ``code`` of :func:`run_episode` when a prediction is not finite.
BAD_PREDICTION = 4


@numba.njit(cache=True, error_model="numpy")
def run_episode(model, x0, P0, Q, R, sensor, gates, known, blk_poses, blk_covs, tail_u, dt, z,
                ids, offsets, capacity):
    """Predict block s, update with scan s, for every scan; then the tail (module docstring)."""
    S, L = blk_poses.shape[0], blk_poses.shape[1]
    r = tail_u.shape[0]
    T = S * L + r
    C = 3 + 2 * capacity
    x = np.zeros(C)
    P = np.zeros((C, C))
    work = np.empty(C * C)
    lm = np.zeros((3, capacity), dtype=np.int64)
    pending = np.zeros(2)
    meta = np.zeros(3, dtype=np.int64)
    meta[0] = 3
    x[0], x[1], x[2] = x0[0], x0[1], core._wrap(x0[2])
    for i in range(3):
        for j in range(3):
            P[i, j] = P0[i, j]
    M = z.shape[0]
    poses = np.empty((T + 1, 3))
    covs = np.empty((T + 1, 3, 3))
    n_lm = np.zeros(T + 1, dtype=np.int64)
    status = np.empty(M, dtype=np.int8)
    landmark_id = np.empty(M, dtype=np.int64)
    nis = np.empty(M)
    n_nis = 0
    for i in range(3):
        poses[0, i] = x[i]
        for j in range(3):
            covs[0, i, j] = P[i, j]
    bp = np.empty((L, 3))
    bc = np.empty((L, 3, 3))
    for s in range(S):
        if not core.apply_increment(x, P, pending, blk_poses[s], blk_covs[s], bp, bc):
            return (BAD_PREDICTION, s, poses, covs, n_lm, status, landmark_id, nis, n_nis, x, lm,
                    meta)
        base = s * L
        for t in range(L):
            n_lm[base + 1 + t] = (meta[0] - 3) // 2
            for i in range(3):
                poses[base + 1 + t, i] = bp[t, i]
                for j in range(3):
                    covs[base + 1 + t, i, j] = bc[t, i, j]
        a, b = offsets[s], offsets[s + 1]
        k = b - a
        zs = np.empty((k, 2))
        ids_s = np.empty(k, dtype=np.int64)
        for t in range(k):
            zs[t, 0], zs[t, 1] = z[a + t, 0], z[a + t, 1]
            ids_s[t] = ids[a + t]
        x, P, work, lm = core.reserve(x, P, work, lm, meta[0], meta[0] + 2 * k)
        st = np.empty(k, dtype=np.int8)
        lid = np.empty(k, dtype=np.int64)
        nis_s = np.empty(k)
        code, n_s, _, _ = core.update(x, P, work, lm, pending, meta, zs, ids_s, known, R, sensor,
                                      gates, 0.0, False, False, st, lid, nis_s)
        if code != core.OK:
            return code, s, poses, covs, n_lm, status, landmark_id, nis, n_nis, x, lm, meta
        for t in range(k):
            status[a + t] = st[t]
            landmark_id[a + t] = lid[t]
        for t in range(n_s):
            nis[n_nis + t] = nis_s[t]
        n_nis += n_s
        end = base + L
        n_lm[end] = (meta[0] - 3) // 2
        for i in range(3):
            poses[end, i] = x[i]
            for j in range(3):
                covs[end, i, j] = P[i, j]
    if r:
        dts = np.full(r, dt)
        tp = np.empty((r, 3))
        tc = np.empty((r, 3, 3))
        bad = core.predict_steps(model, x, P, pending, tail_u, dts, Q, np.zeros((3, 3)), tp, tc)
        if bad >= 0:
            return (BAD_PREDICTION, S * L + bad, poses, covs, n_lm, status, landmark_id, nis,
                    n_nis, x, lm, meta)
        for t in range(r):
            n_lm[S * L + 1 + t] = (meta[0] - 3) // 2
            for i in range(3):
                poses[S * L + 1 + t, i] = tp[t, i]
                for j in range(3):
                    covs[S * L + 1 + t, i, j] = tc[t, i, j]
    core.flush(x, P, pending, meta)
    return core.OK, -1, poses, covs, n_lm, status, landmark_id, nis, n_nis, x, lm, meta
