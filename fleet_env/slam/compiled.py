"""Compiled (numba) EKF-SLAM core over plain arrays, SPEC §5 / thesis (3.17)–(3.47) corrected.

The same equations as the numpy reference (:mod:`fleet_env.slam.ekf`,
:mod:`fleet_env.slam.prediction`, :mod:`fleet_env.slam.models`), written as loops over the
non-zero entries; :class:`~fleet_env.slam.ekf.EKFSLAM` calls it by default
(``backend="compiled"``). The numbers agree with the numpy path to rounding (the tests hold
them to 1e-9 over whole episodes), not bit for bit: BLAS sums in another order.

Every entry point is ``@numba.njit(cache=True)`` and can be called from other njit code
(:func:`fleet_env.slam.compiled_run.run_episode` does); the private helpers are inlined into
them. Nothing is compiled before the first call, and the default env's pooled leader
realisations use the numpy filter, so it never compiles this module.

Filter state (arrays owned by the caller, C = 3 + 2 · capacity)
----------------------------------------------------------------
``x`` float64 (C,)
    State ``[x, y, φ, m_1x, m_1y, …]``; entries ``[:n]`` are used.
``P`` float64 (C, C), ``work`` float64 (C · C,)
    Covariance (``[:n, :n]`` used, kept exactly symmetric) and scratch of the same size.
``lm`` int64 (3, capacity)
    Per landmark slot: row :data:`IDS` the id, :data:`HITS` the scans that observed it,
    :data:`VISITS` the scans in which it was predicted in view (tentative landmarks).
``pending`` float64 (2,)
    Displacement ``Δp`` whose cross-covariance transform ``I + W(Δp) e_φᵀ`` is still owed.
``meta`` int64 (3,)
    ``[n, n_updates, next_id]``: used state size, updates so far, next id of a new landmark
    (``"nearest"`` association).

Settings arrays
---------------
``model`` float64 (5,): ``[kind, L_w, a, b, H]``, kind :data:`UNICYCLE` or :data:`CAR`
(:func:`model_params`); ``Q`` (2, 2), ``Q_f`` (3, 3) (zeros: none), ``R`` (2, 2);
``sensor`` float64 (3,): ``[min_range, max_range, half_fov]``; ``gates`` float64 (4,):
``[accept_gate, new_gate, probation_scans, min_hits]``.

Entry points
------------
``predict_steps(model, x, P, pending, u (n, 2), dt (n,), Q, Q_f, poses (n, 3), covs (n, 3, 3))``
    n Euler steps (SPEC (3.46) corrected) of the vehicle block; commits only if all are finite;
    returns −1, or the first step that is not (int).
``apply_increment(x, P, pending, inc_poses (n, 3), inc_covs (n, 3, 3), poses, covs) -> bool``
    A pre-integrated block (:func:`fleet_env.slam.prediction.preintegrate`); commits if finite.
``flush(x, P, pending, meta)``
    Apply the pending cross-covariance transform.
``reserve(x, P, work, lm, n, need) -> (x, P, work, lm)``
    The same arrays, or copies with capacity doubled as needed for ``need`` state entries.
``update(x, P, work, lm, pending, meta, z (k, 2), ids (k,), known, R, sensor, gates,
bearing_offset, raise_invalid, hold_new, status (k,) int8, landmark_id (k,) int64, nis (k,))``
    Returns ``(code, n_nis, joint_nis, n_pruned)``; ``nis[:n_nis]`` are the associated
    observations' NIS in scan order, ``ids`` is read only with ``known``. One scan (screening,
    association, Joseph-form correction, augmentation, tentative
    landmarks; with ``hold_new`` the new-landmark observations are left to the caller, e.g. the
    track-and-reject rule of :mod:`fleet_env.slam.tentative`). ``z`` is overwritten (bearings wrapped). Needs capacity for ``k`` new landmarks
    (:func:`reserve` with ``need = meta[0] + 2k``). ``code``: :data:`OK`, :data:`BAD_CORRECTION`
    (nothing changed), :data:`BAD_LANDMARK` (the correction was committed, no landmark added),
    :data:`BAD_ROWS` (an invalid row with ``raise_invalid``; nothing changed), :data:`NO_ROOM`
    (capacity for fewer than k new landmarks; nothing changed).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fleet_env.slam.models import CarLikeModel, MotionModel, UnicycleModel

__all__ = ["BAD_CORRECTION", "BAD_LANDMARK", "BAD_ROWS", "CAR", "HITS", "IDS", "NO_ROOM", "OK",
           "UNICYCLE", "VISITS", "apply_increment", "flush", "model_params", "predict_steps",
           "reserve", "update"]

UNICYCLE, CAR = 0.0, 1.0
IDS, HITS, VISITS = 0, 1, 2
OK, BAD_CORRECTION, BAD_LANDMARK, BAD_ROWS, NO_ROOM = 0, 1, 2, 3, 5
# ObsStatus codes (fleet_env.slam.association), as literals for numba
_ASSOCIATED, _NEW, _AMBIGUOUS, _INVALID, _OUT_OF_VIEW = 0, 1, 2, 3, 4
_MAX_RANGE = 1e6  # fleet_env.slam.ekf.MAX_RANGE
_ROW_BLOCK = 64  # rows per GEMM block of the covariance update (a block stays in cache)
_TWO_PI = 2.0 * math.pi

_jit = numba.njit(cache=True, error_model="numpy")
# private helpers are inlined into the public functions at numba-IR level: each public function
# is then compiled once, not once on its own and once more with every helper linked in
_inline = numba.njit(cache=True, error_model="numpy", inline="always")


def model_params(motion: MotionModel) -> np.ndarray | None:
    """``[kind, L_w, a, b, H]`` of a motion model the core knows, ``None`` for any other."""
    if type(motion) is CarLikeModel:
        return np.array([CAR, motion.wheelbase, motion.laser_forward, motion.laser_left,
                         motion.encoder_offset])
    if type(motion) is UnicycleModel:
        return np.array([UNICYCLE, 0.0, 0.0, 0.0, 0.0])
    return None


@_inline
def _wrap(a):
    """:func:`fleet_env.geometry.wrap_angle` of one angle (same operations)."""
    if -math.pi < a <= math.pi:
        return a
    if not math.isfinite(a):
        return math.nan
    w = a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)
    if w > math.pi:
        return w - _TWO_PI
    if w <= -math.pi:
        return w + _TWO_PI
    return w


@_inline
def _twist(model, u0, u1, xi, J):
    """Body twist ``ξ(u)`` (3,) and ``∂ξ/∂u`` (3, 2) into ``xi``, ``J``, SPEC §5.1 (models.py)."""
    if model[0] == UNICYCLE:
        xi[0], xi[1], xi[2] = u0, 0.0, u1
        J[:] = 0.0
        J[0, 0] = 1.0
        J[2, 1] = 1.0
        return
    L, a, b, H = model[1], model[2], model[3], model[4]
    t = math.tan(u1)
    den = L - H * t
    V = u0 * L / den
    dV_dve = L / den
    ca = math.cos(u1)
    dV_da = H * L * u0 / (den**2 * ca**2)
    omega = V * t / L
    xi[0], xi[1], xi[2] = V - b * omega, a * omega, omega
    dw_dve = dV_dve * t / L
    dw_da = (dV_da * t + V / ca**2) / L
    J[0, 0], J[0, 1] = dV_dve - b * dw_dve, dV_da - b * dw_da
    J[1, 0], J[1, 1] = a * dw_dve, a * dw_da
    J[2, 0], J[2, 1] = dw_dve, dw_da


@_inline
def _rotation(c, s):
    """``R₃ = [[c, −s, 0], [s, c, 0], [0, 0, 1]]`` (3, 3)."""
    R3 = np.zeros((3, 3))
    R3[0, 0], R3[0, 1], R3[1, 0], R3[1, 1], R3[2, 2] = c, -s, s, c, 1.0
    return R3


@_inline
def _sandwich(A, C, out):
    """``out = A C Aᵀ`` of d × d matrices (``out`` may not alias ``C``)."""
    d = A.shape[0]
    for i in range(d):
        for j in range(d):
            acc = 0.0
            for p in range(d):
                for q in range(d):
                    acc += A[i, p] * C[p, q] * A[j, q]
            out[i, j] = acc


@_jit
def predict_steps(model, x, P, pending, u, dt, Q, Q_f, poses, covs):
    """n Euler steps of the vehicle block, SPEC §5.1 / thesis (3.46) corrected.

    ``x_v ← x_v + T R(φ) ξ(u)``, ``P_vv ← F_x P_vv F_xᵀ + F_u Q F_uᵀ + T R₃ Q_f R₃ᵀ`` with
    ``F_x = I + [−T ẏ, T ẋ, 0]ᵀ e_φᵀ``, ``F_u = T R₃(φ) ∂ξ/∂u``; the displacement is added to
    ``pending``. Writes the pose and covariance after each step into ``poses``, ``covs`` and
    commits them only if all are finite. Returns −1, or the first non-finite step.
    """
    xi = np.empty(3)
    J = np.empty((3, 2))
    Fu = np.empty((3, 2))
    A = np.empty((3, 3))
    M = np.empty((3, 3))
    B = np.empty((3, 3))
    G = np.empty((3, 3))
    w = np.zeros(3)
    px, py, ph = x[0], x[1], x[2]
    ok = True
    for i in range(3):
        for j in range(3):
            B[i, j] = P[i, j]
    d0, d1 = 0.0, 0.0
    for k in range(u.shape[0]):
        T = dt[k]
        _twist(model, u[k, 0], u[k, 1], xi, J)
        c, s = math.cos(ph), math.sin(ph)
        rx, ry = c * xi[0] - s * xi[1], s * xi[0] + c * xi[1]
        wx, wy = -T * ry, T * rx  # F_x = I + [wx, wy, 0]ᵀ e_φᵀ
        for j in range(2):
            Fu[0, j] = T * (c * J[0, j] - s * J[1, j])
            Fu[1, j] = T * (s * J[0, j] + c * J[1, j])
            Fu[2, j] = T * J[2, j]
        # A = F_x B F_xᵀ: B + w b₃ᵀ + b₃ wᵀ + B₃₃ w wᵀ
        w[0], w[1] = wx, wy
        for i in range(3):
            for j in range(3):
                A[i, j] = B[i, j] + w[i] * B[2, j] + B[i, 2] * w[j] + B[2, 2] * w[i] * w[j]
        for i in range(3):  # M = F_u Q F_uᵀ
            for j in range(3):
                acc = 0.0
                for p in range(2):
                    for q in range(2):
                        acc += Fu[i, p] * Q[p, q] * Fu[j, q]
                M[i, j] = acc
        _sandwich(_rotation(c, s), Q_f, G)  # model noise R₃ Q_f R₃ᵀ per second
        for i in range(3):
            for j in range(3):
                B[i, j] = A[i, j] + (M[i, j] + T * G[i, j])
        for i in range(3):
            for j in range(i + 1, 3):
                v = 0.5 * (B[i, j] + B[j, i])
                B[i, j] = v
                B[j, i] = v
        px += T * rx
        py += T * ry
        ph = _wrap(ph + T * xi[2])
        d0 += T * rx
        d1 += T * ry
        poses[k, 0], poses[k, 1], poses[k, 2] = px, py, ph
        for i in range(3):
            for j in range(3):
                covs[k, i, j] = B[i, j]
        for i in range(3):
            for j in range(3):
                ok = ok and math.isfinite(B[i, j])
        if not (ok and math.isfinite(px) and math.isfinite(py) and math.isfinite(ph)):
            return k
    if not (math.isfinite(d0) and math.isfinite(d1)):
        return u.shape[0] - 1
    x[0], x[1], x[2] = px, py, ph
    for i in range(3):
        for j in range(3):
            P[i, j] = B[i, j]
    pending[0] += d0
    pending[1] += d1
    return -1


@_jit
def apply_increment(x, P, pending, inc_poses, inc_covs, poses, covs):
    """Apply one pre-integrated block, SPEC §5.1 (``prediction.apply_increment``).

    ``d_j = R(φ₀) p_j``, ``P_j = A_j P_vv Aᵀ_j + R₃ C_j R₃ᵀ`` with ``A_j = I + W(d_j) e_φᵀ``;
    writes ``poses``, ``covs`` (n, ·) and commits the last (and ``pending += d_n``) if all finite.
    """
    n = inc_poses.shape[0]
    c, s = math.cos(x[2]), math.sin(x[2])
    R3 = _rotation(c, s)
    G = np.empty((3, 3))
    w = np.zeros(3)
    d0, d1 = 0.0, 0.0
    ok = True
    for k in range(n):
        d0 = inc_poses[k, 0] * c + inc_poses[k, 1] * -s
        d1 = inc_poses[k, 0] * s + inc_poses[k, 1] * c
        w[0], w[1] = -d1, d0
        _sandwich(R3, inc_covs[k], G)
        for i in range(3):
            for j in range(3):
                covs[k, i, j] = (P[i, j] + w[i] * P[2, j] + P[i, 2] * w[j]
                                 + P[2, 2] * w[i] * w[j]) + G[i, j]
        for i in range(3):
            for j in range(i + 1, 3):
                v = 0.5 * (covs[k, i, j] + covs[k, j, i])
                covs[k, i, j] = v
                covs[k, j, i] = v
        poses[k, 0], poses[k, 1] = x[0] + d0, x[1] + d1
        poses[k, 2] = _wrap(x[2] + inc_poses[k, 2])
        for i in range(3):
            ok = ok and math.isfinite(poses[k, i])
            for j in range(3):
                ok = ok and math.isfinite(covs[k, i, j])
    if not (ok and math.isfinite(d0) and math.isfinite(d1)):
        return False
    if n:
        x[0], x[1], x[2] = poses[n - 1, 0], poses[n - 1, 1], poses[n - 1, 2]
        for i in range(3):
            for j in range(3):
                P[i, j] = covs[n - 1, i, j]
        pending[0] += d0
        pending[1] += d1
    return True


@_jit
def flush(x, P, pending, meta):
    """``P_vm ← (I + W(Δp) e_φᵀ) P_vm`` for the pending ``Δp``, SPEC §5.1."""
    n = meta[0]
    dx, dy = pending[0], pending[1]
    if n > 3 and (dx != 0.0 or dy != 0.0):
        for j in range(3, n):
            P[0, j] -= dy * P[2, j]
            P[1, j] += dx * P[2, j]
            P[j, 0] = P[0, j]
            P[j, 1] = P[1, j]
    pending[0] = 0.0
    pending[1] = 0.0


@_jit
def reserve(x, P, work, lm, n, need):
    """Arrays with room for ``need`` state entries: the same, or copies of capacity
    ``max(2 C − 3, need)`` (geometric growth, as :meth:`EKFSLAM._reserve`)."""
    cap = x.shape[0]
    if need <= cap:
        return x, P, work, lm
    new = max(2 * cap - 3, need)
    x2 = np.zeros(new)
    P2 = np.zeros((new, new))
    for i in range(n):
        x2[i] = x[i]
        for j in range(n):
            P2[i, j] = P[i, j]
    lm2 = np.zeros((3, (new - 3) // 2), dtype=np.int64)
    for r in range(3):
        for j in range(lm.shape[1]):
            lm2[r, j] = lm[r, j]
    return x2, P2, np.empty(new * new), lm2


@_inline
def _observe(x, j, bearing_offset, out):
    """``ẑ = (ρ, β)`` of landmark slot j and ``H = [H_v, H_m]`` (2, 5), SPEC §5.2; ``out`` (2, 5)
    gets H, returns ``(ρ, β)``."""
    dx = x[3 + 2 * j] - x[0]
    dy = x[4 + 2 * j] - x[1]
    q = dx * dx + dy * dy
    rho = math.sqrt(q)
    beta = _wrap(math.atan2(dy, dx) - x[2] + bearing_offset)
    out[0, 3] = dx / rho
    out[0, 4] = dy / rho
    out[1, 3] = -dy / q
    out[1, 4] = dx / q
    out[0, 0], out[0, 1] = -out[0, 3], -out[0, 4]
    out[1, 0], out[1, 1] = -out[1, 3], -out[1, 4]
    out[0, 2] = 0.0
    out[1, 2] = -1.0
    return rho, beta


@_inline
def _in_view(rho, beta, sensor):
    return rho >= sensor[0] and rho <= sensor[1] and abs(beta) <= sensor[2]


@_inline
def _maha2(a, b, S00, S01, S10, S11):
    """``νᵀ S⁻¹ ν`` of a 2-vector by Cramer's rule (``association.mahalanobis2``)."""
    det = S00 * S11 - S01 * S10
    return (S11 * a * a - (S01 + S10) * a * b + S00 * b * b) / det


@_inline
def _screen(z, sensor, status):
    """Mark INVALID / OUT_OF_VIEW rows (others AMBIGUOUS), zero invalid rows, wrap bearings.
    Returns the number of invalid rows."""
    n_bad = 0
    for r in range(z.shape[0]):
        rho, beta = z[r, 0], z[r, 1]
        valid = (math.isfinite(rho) and math.isfinite(beta) and rho > 0.0
                 and rho <= _MAX_RANGE)
        if not valid:
            n_bad += 1
            z[r, 0] = 0.0
            z[r, 1] = 0.0
            status[r] = _INVALID
            continue
        z[r, 1] = _wrap(beta)
        status[r] = _AMBIGUOUS if _in_view(z[r, 0], z[r, 1], sensor) else _OUT_OF_VIEW
    return n_bad


@_inline
def _nearest(x, P, z, use, n_use, N, R, gates, bearing_offset, slots, status):
    """χ²-gated nearest neighbour with greedy one-to-one assignment, SPEC §5.4 steps 1–5:
    ``slots[r]`` the landmark of usable row r (−1: none), ``status[r]`` ASSOCIATED/NEW/AMBIGUOUS."""
    H = np.empty((2, 5))
    zh = np.empty((N, 2))
    S = np.empty((N, 2, 2))
    for j in range(N):  # ẑ_j and S_j = H_j B_j H_jᵀ + R, B_j the (vehicle, landmark j) block
        zh[j, 0], zh[j, 1] = _observe(x, j, bearing_offset, H)
        idx = (0, 1, 2, 3 + 2 * j, 4 + 2 * j)
        for r in range(2):
            for c in range(2):
                acc = 0.0
                for p in range(5):
                    hb = 0.0
                    for q in range(5):
                        hb += H[r, q] * P[idx[q], idx[p]]
                    acc += hb * H[c, p]
                S[j, r, c] = acc + R[r, c]
    D2 = np.empty((n_use, N))
    n_pairs = 0
    for a in range(n_use):
        r = use[a]
        for j in range(N):
            nu0 = z[r, 0] - zh[j, 0]
            nu1 = _wrap(z[r, 1] - zh[j, 1])
            D2[a, j] = _maha2(nu0, nu1, S[j, 0, 0], S[j, 0, 1], S[j, 1, 0], S[j, 1, 1])
            if D2[a, j] < gates[0]:
                n_pairs += 1
    pair_d = np.empty(n_pairs)
    pair_o = np.empty(n_pairs, dtype=np.int64)
    pair_l = np.empty(n_pairs, dtype=np.int64)
    p = 0
    for a in range(n_use):  # row-major, as np.nonzero
        for j in range(N):
            if D2[a, j] < gates[0]:
                pair_d[p], pair_o[p], pair_l[p] = D2[a, j], a, j
                p += 1
    order = np.empty(n_pairs, dtype=np.int64)
    for t in range(n_pairs):  # stable insertion sort by D² (few gated pairs per scan)
        j = t
        while j > 0 and pair_d[order[j - 1]] > pair_d[t]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = t
    taken = np.zeros(N, dtype=np.bool_)
    for a in range(n_use):
        slots[a] = -1
    for t in range(n_pairs):
        o, j = pair_o[order[t]], pair_l[order[t]]
        if slots[o] < 0 and not taken[j]:
            slots[o] = j
            taken[j] = True
    for a in range(n_use):
        dmin = math.inf
        for j in range(N):
            d = D2[a, j]
            if d < dmin or math.isnan(d):
                dmin = d
                if math.isnan(d):
                    break
        st = _AMBIGUOUS
        if dmin > gates[1]:
            st = _NEW
        if slots[a] >= 0:
            st = _ASSOCIATED
        status[use[a]] = st


@_inline
def _lu_solve(S, B):
    """Solve ``S X = B`` in place of ``B`` (m, c) by LU with partial pivoting (as LAPACK gesv)."""
    m = S.shape[0]
    A = S.copy()
    for k in range(m):
        piv = k
        big = abs(A[k, k])
        for i in range(k + 1, m):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                piv = i
        if piv != k:
            for j in range(m):
                A[k, j], A[piv, j] = A[piv, j], A[k, j]
            for j in range(B.shape[1]):
                B[k, j], B[piv, j] = B[piv, j], B[k, j]
        for i in range(k + 1, m):
            f = A[i, k] / A[k, k]
            A[i, k] = f
            for j in range(k + 1, m):
                A[i, j] -= f * A[k, j]
            for j in range(B.shape[1]):
                B[i, j] -= f * B[k, j]
    for k in range(m - 1, -1, -1):
        for j in range(B.shape[1]):
            acc = B[k, j]
            for i in range(k + 1, m):
                acc -= A[k, i] * B[i, j]
            B[k, j] = acc / A[k, k]


@_inline
def _correct(x, P, work, meta, z, rows, slots, k, R, bearing_offset, nis):
    """Stacked EKF update with the Joseph form, SPEC §5.5 / thesis (3.28)–(3.32) corrected.

    Observations ``z[rows[a]]`` of landmark slots ``slots[a]`` (a < k). With ``U = P Hᵀ``,
    ``S = H P Hᵀ + R``, ``K = U S⁻¹``: ``P ← P − (K Vᵀ + V Kᵀ)``, ``V = U − ½ K S``, which is
    the Joseph form ``(I − KH) P (I − KH)ᵀ + K R Kᵀ``; only the upper triangle is computed and
    mirrored, so P stays exactly symmetric. ``H`` is used through its 3 + 2k non-zero columns.
    Commits only if finite; returns ``(ok, joint NIS)`` and the per-observation NIS in ``nis``.
    """
    n = meta[0]
    m = 2 * k
    H5 = np.empty((m, 5))  # rows 2a, 2a + 1: H of observation a on (vehicle, landmark)
    col = np.empty(k, dtype=np.int64)  # first state column of each landmark
    nu = np.empty(m)
    Hj = np.empty((2, 5))
    for a in range(k):
        zh0, zh1 = _observe(x, slots[a], bearing_offset, Hj)
        col[a] = 3 + 2 * slots[a]
        for r in range(2):
            for c in range(5):
                H5[2 * a + r, c] = Hj[r, c]
        nu[2 * a] = z[rows[a], 0] - zh0
        nu[2 * a + 1] = _wrap(z[rows[a], 1] - zh1)  # SPEC §5.2: wrap the bearing innovation
    Ut = np.empty((m, n))  # (P Hᵀ)ᵀ = H P (P is kept exactly symmetric): rows of P
    for r in range(m):
        s = col[r // 2]
        h0, h1, h2, h3, h4 = H5[r, 0], H5[r, 1], H5[r, 2], H5[r, 3], H5[r, 4]
        for i in range(n):
            Ut[r, i] = (P[0, i] * h0 + P[1, i] * h1 + P[2, i] * h2 + P[s, i] * h3
                        + P[s + 1, i] * h4)
    S = np.empty((m, m))
    for r in range(m):
        s = col[r // 2]
        for c in range(m):
            S[r, c] = (H5[r, 0] * Ut[c, 0] + H5[r, 1] * Ut[c, 1] + H5[r, 2] * Ut[c, 2]
                       + H5[r, 3] * Ut[c, s] + H5[r, 4] * Ut[c, s + 1])
    for a in range(k):
        for r in range(2):
            for c in range(2):
                S[2 * a + r, 2 * a + c] += R[r, c]
    for i in range(m):
        for j in range(i + 1, m):
            v = 0.5 * (S[i, j] + S[j, i])
            S[i, j] = v
            S[j, i] = v
    X = np.empty((m, n + 1))  # S⁻¹ [Uᵀ, ν]
    for r in range(m):
        for i in range(n):
            X[r, i] = Ut[r, i]
        X[r, n] = nu[r]
    _lu_solve(S, X)  # X[:, :n] = Kᵀ
    dx = np.zeros(n)
    Vt = np.empty((m, n))  # (U − ½ K S)ᵀ
    for r in range(m):
        g = X[r, n]
        for i in range(n):
            dx[i] += Ut[r, i] * g  # K ν = U S⁻¹ ν
            Vt[r, i] = Ut[r, i]
    for r in range(m):
        for c in range(m):
            f = 0.5 * S[r, c]
            for i in range(n):
                Vt[r, i] -= f * X[c, i]
    KV = np.empty((n, 2 * m))  # [K, V] and [V, K]: T = K Vᵀ + V Kᵀ = [K, V] [V, K]ᵀ
    VK = np.empty((n, 2 * m))
    for i in range(n):
        for r in range(m):
            KV[i, r] = X[r, i]
            KV[i, m + r] = Vt[r, i]
            VK[i, r] = Vt[r, i]
            VK[i, m + r] = X[r, i]
    # Only T's upper triangle is needed: GEMMs (BLAS) of row blocks [a, b) against columns
    # [a, n) (about half the flops of the full product).
    bad = 0
    for i in range(n):
        bad |= dx[i] - dx[i] != 0.0  # NaN for ±inf and NaN
    if not bad and _bounded(KV, VK, P, n):
        # |T_ij| <= 2m max|KV| max|VK| and |P_ij| <= max P_ii are far from overflow: every new
        # entry is finite, so each block is committed as soon as it is computed (in cache)
        for i in range(n):
            x[i] += dx[i]
        x[2] = _wrap(x[2])  # SPEC §5.2: wrap the heading after every update
        for a in range(0, n, _ROW_BLOCK):
            b = min(a + _ROW_BLOCK, n)
            Tb = work[: (b - a) * (n - a)].reshape((b - a, n - a))
            np.dot(KV[a:b], VK[a:].T, Tb)
            _commit_block(P, Tb, a, b, n)
        meta[1] += 1
        return True, _nis(nu, X, S, k, n, nis)
    # otherwise (absurd but finite inputs): all blocks of the new P first, committed only if
    # every entry is finite
    start = 0
    for a in range(0, n, _ROW_BLOCK):
        b = min(a + _ROW_BLOCK, n)
        Tb = work[start : start + (b - a) * (n - a)].reshape((b - a, n - a))
        np.dot(KV[a:b], VK[a:].T, Tb)
        for i in range(b - a):
            Pi = P[a + i]
            Ti = Tb[i]
            for j in range(i, n - a):
                v = Pi[a + j] - Ti[j]
                Ti[j] = v
                bad |= v - v != 0.0
        start += (b - a) * (n - a)
    if bad:
        return False, 0.0
    for i in range(n):
        x[i] += dx[i]
    x[2] = _wrap(x[2])  # SPEC §5.2: wrap the heading after every update
    start = 0
    for a in range(0, n, _ROW_BLOCK):  # the new upper triangle, mirrored
        b = min(a + _ROW_BLOCK, n)
        Tb = work[start : start + (b - a) * (n - a)].reshape((b - a, n - a))
        for i in range(a, b):
            Pi = P[i]
            Ti = Tb[i - a]
            for j in range(i, n):
                Pi[j] = Ti[j - a]
        _mirror_block(P, a, b, n)
        start += (b - a) * (n - a)
    # SPEC §5.5 re-symmetrises P every few updates; here P is exactly symmetric after each one
    meta[1] += 1
    return True, _nis(nu, X, S, k, n, nis)


@_inline
def _bounded(KV, VK, P, n):
    """Whether ``[K, V] [V, K]ᵀ`` and ``P`` minus it certainly stay far from overflow."""
    big_a = 0.0
    big_b = 0.0
    for i in range(n):
        for r in range(KV.shape[1]):
            big_a = max(big_a, abs(KV[i, r]))
            big_b = max(big_b, abs(VK[i, r]))
    big_p = 0.0
    for i in range(n):
        big_p = max(big_p, abs(P[i, i]))
    return KV.shape[1] * big_a * big_b < 1e150 and big_p < 1e150


@_inline
def _mirror_block(P, a, b, n):
    """``P[j, i] = P[i, j]`` for the rows ``[a, b)`` of the upper triangle."""
    for j in range(a, n):  # column j of the block's rows: a few cache lines, reused over j
        Pj = P[j]
        for i in range(a, min(b, j + 1)):
            Pj[i] = P[i, j]


@_inline
def _commit_block(P, Tb, a, b, n):
    """``P ← P − T`` on rows ``[a, b)`` of the upper triangle (``Tb`` the block), mirrored."""
    for i in range(a, b):
        Pi = P[i]
        Ti = Tb[i - a]
        for j in range(i, n):
            Pi[j] -= Ti[j - a]
    _mirror_block(P, a, b, n)


@_inline
def _nis(nu, X, S, k, n, nis):
    """The stacked NIS ``νᵀ S⁻¹ ν`` (returned) and each observation's own (into ``nis``)."""
    joint = 0.0
    for r in range(2 * k):
        joint += nu[r] * X[r, n]
    for a in range(k):
        i = 2 * a
        nis[a] = _maha2(nu[i], nu[i + 1], S[i, i], S[i, i + 1], S[i + 1, i], S[i + 1, i + 1])
    return joint


@_inline
def _augment(x, P, lm, meta, z, rows, q, new_ids, R, bearing_offset):
    """Append landmarks ``g(x_v, z)`` with full cross-covariance, SPEC §5.3; commits if finite."""
    n = meta[0]
    G = np.empty((2 * q, 3))
    GRG = np.empty((2 * q, 2))  # rows 2j, 2j + 1: G_z R G_zᵀ of new landmark j
    Gz = np.empty((2, 2))
    GzRGz = np.empty((2, 2))
    mpos = np.empty(2 * q)
    ok = True
    for j in range(q):
        rho, beta = z[rows[j], 0], z[rows[j], 1]
        ang = x[2] + beta - bearing_offset
        c, s = math.cos(ang), math.sin(ang)
        G[2 * j, 0], G[2 * j, 1], G[2 * j, 2] = 1.0, 0.0, -rho * s
        G[2 * j + 1, 0], G[2 * j + 1, 1], G[2 * j + 1, 2] = 0.0, 1.0, rho * c
        Gz[0, 0], Gz[0, 1], Gz[1, 0], Gz[1, 1] = c, -rho * s, s, rho * c
        _sandwich(Gz, R, GzRGz)
        for r in range(2):
            for cc in range(2):
                GRG[2 * j + r, cc] = GzRGz[r, cc]
        mpos[2 * j] = x[0] + rho * c
        mpos[2 * j + 1] = x[1] + rho * s
        ok = ok and math.isfinite(mpos[2 * j]) and math.isfinite(mpos[2 * j + 1])
    cross = np.empty((2 * q, n))  # G_v P_{v,x}
    for r in range(2 * q):
        for i in range(n):
            cross[r, i] = G[r, 0] * P[0, i] + G[r, 1] * P[1, i] + G[r, 2] * P[2, i]
            ok = ok and math.isfinite(cross[r, i])
    block = np.empty((2 * q, 2 * q))
    for r in range(2 * q):
        for c in range(2 * q):
            block[r, c] = cross[r, 0] * G[c, 0] + cross[r, 1] * G[c, 1] + cross[r, 2] * G[c, 2]
            if r // 2 == c // 2:
                block[r, c] += GRG[r, c % 2]
            ok = ok and math.isfinite(block[r, c])
    if not ok:
        return False
    for r in range(2 * q):
        for i in range(n):
            P[n + r, i] = cross[r, i]
            P[i, n + r] = cross[r, i]
        for c in range(2 * q):
            P[n + r, n + c] = 0.5 * (block[r, c] + block[c, r])
        x[n + r] = mpos[r]
    first = (n - 3) // 2
    for j in range(q):
        lm[IDS, first + j] = new_ids[j]
        lm[HITS, first + j] = 1
        lm[VISITS, first + j] = 1
    meta[0] = n + 2 * q
    return True


@_inline
def _remove(x, P, lm, meta, slot):
    """Delete landmark ``slot`` (marginalise it out) by moving the last landmark into its place."""
    n = meta[0]
    last = (n - 3) // 2 - 1
    if slot != last:
        s, t = 3 + 2 * slot, 3 + 2 * last
        x[s], x[s + 1] = x[t], x[t + 1]
        for r in range(2):
            for i in range(n):
                P[s + r, i] = P[t + r, i]
        for r in range(2):
            for i in range(n):
                P[i, s + r] = P[i, t + r]
        for row in range(3):
            lm[row, slot] = lm[row, last]
    meta[0] = n - 2


@_inline
def _manage_tentative(x, P, lm, meta, n_old, seen, n_seen, sensor, gates, bearing_offset):
    """Count visits of tentative landmarks, delete those that fail probation, SPEC §5.4 step 6."""
    min_hits = gates[3]
    probation = gates[2]
    H = np.empty((2, 5))
    is_seen = np.zeros(n_old, dtype=np.bool_)
    for a in range(n_seen):
        if seen[a] < n_old:
            is_seen[seen[a]] = True
    failed = np.empty(n_old, dtype=np.int64)
    n_failed = 0
    for j in range(n_old):
        if lm[HITS, j] >= min_hits:
            continue
        rho, beta = _observe(x, j, bearing_offset, H)
        if _in_view(rho, beta, sensor) or is_seen[j]:
            lm[VISITS, j] += 1
        if lm[VISITS, j] >= probation and lm[HITS, j] < min_hits:
            failed[n_failed] = j
            n_failed += 1
    for t in range(n_failed - 1, -1, -1):  # descending slots
        _remove(x, P, lm, meta, failed[t])
    return n_failed


@_jit
def update(x, P, work, lm, pending, meta, z, ids, known, R, sensor, gates, bearing_offset,
           raise_invalid, hold_new, status, landmark_id, nis):
    """One scan: screen, associate, correct (SPEC §5.5), initialise new landmarks (SPEC §5.3;
    not with ``hold_new``: they stay status NEW with landmark_id −1 for the caller), manage
    tentative landmarks (SPEC §5.4 step 6; ``"nearest"`` only). See the module docstring."""
    k = z.shape[0]
    if (meta[0] + 2 * k > x.shape[0] or P.shape[0] < x.shape[0] or P.shape[1] < x.shape[0]
            or work.shape[0] < x.shape[0] * x.shape[0] or 2 * lm.shape[1] + 3 < x.shape[0]):
        return NO_ROOM, 0, 0.0, 0
    n_bad = _screen(z, sensor, status)
    if n_bad and raise_invalid:
        return BAD_ROWS, 0, 0.0, 0
    flush(x, P, pending, meta)
    n_old = (meta[0] - 3) // 2
    use = np.empty(k, dtype=np.int64)
    n_use = 0
    for r in range(k):
        if status[r] == _AMBIGUOUS:
            use[n_use] = r
            n_use += 1
    slots = np.empty(n_use, dtype=np.int64)
    for a in range(n_use):
        slots[a] = -1
    if known:
        for a in range(n_use):
            r = use[a]
            for j in range(n_old):
                if lm[IDS, j] == ids[r]:
                    slots[a] = j
                    break
            status[r] = _ASSOCIATED if slots[a] >= 0 else _NEW
    else:
        _nearest(x, P, z, use, n_use, n_old, R, gates, bearing_offset, slots, status)
    rows = np.empty(n_use, dtype=np.int64)
    seen = np.empty(n_use, dtype=np.int64)
    n_seen = 0
    for a in range(n_use):
        if slots[a] >= 0:
            rows[n_seen] = use[a]
            seen[n_seen] = slots[a]
            n_seen += 1
    joint = 0.0
    if n_seen:
        ok, joint = _correct(x, P, work, meta, z, rows, seen, n_seen, R, bearing_offset, nis)
        if not ok:
            return BAD_CORRECTION, 0, 0.0, 0
    for r in range(k):
        landmark_id[r] = -1
    for a in range(n_seen):
        landmark_id[rows[a]] = lm[IDS, seen[a]]
        lm[HITS, seen[a]] += 1
    q = 0
    new_ids = np.empty(n_use, dtype=np.int64)
    for a in range(n_use):
        r = use[a]
        if status[r] == _NEW and not hold_new:
            rows[q] = r
            if known:
                new_ids[q] = ids[r]
            else:
                new_ids[q] = meta[2] + q
            q += 1
    if not known:
        meta[2] += q
    if q:
        if not _augment(x, P, lm, meta, z, rows, q, new_ids, R, bearing_offset):
            return BAD_LANDMARK, n_seen, joint, 0
        for j in range(q):
            landmark_id[rows[j]] = new_ids[j]
    n_pruned = 0
    if not known and gates[2] > 0 and gates[3] > 1:
        n_pruned = _manage_tentative(x, P, lm, meta, n_old, seen, n_seen, sensor, gates,
                                     bearing_offset)
    return OK, n_seen, joint, n_pruned
