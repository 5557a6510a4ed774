"""EKF-SLAM with range–bearing landmarks, SPEC §5 / thesis (3.17)–(3.47).

State ``x = [x, y, φ, m_1x, m_1y, …]`` (vehicle block first, then landmarks), covariance ``P``.

Cost per call, with ``D`` the state size and ``k`` the observations of a scan:

* :meth:`EKFSLAM.predict` / :meth:`EKFSLAM.predict_many`: O(1) in the map size. Only the 3 × 3
  vehicle block is propagated; the vehicle–map cross-covariance transform ``I + W(Δp) e_φᵀ`` of
  any number of steps is kept as one displacement and applied (O(D)) before the next update
  (see :mod:`fleet_env.slam.prediction`).
* :meth:`EKFSLAM.update`: O(D · k) for gating and the gain, one O(D² · k) rank-2k update of P.
  ``H`` is never formed densely: only its 3 + 2k non-zero columns are used.

The covariance buffer grows geometrically (capacity doubles), so adding a landmark copies O(D²)
only when the capacity runs out, and deleting one (tentative-landmark pruning) swaps the last
landmark into its place (O(D)).

Two backends share the state arrays: ``backend="compiled"`` (the default) runs each call in the
numba core :mod:`fleet_env.slam.compiled` (compiled on first use, cached on disk);
``backend="numpy"`` is the vectorised numpy reference below, which the tests compare it with.
They agree to rounding, not bit for bit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from fleet_env.validation import (check_array, check_choice, check_count, check_covariance,
                                  check_instance, check_number)
from fleet_env.slam.association import AssociationConfig, ObsStatus, mahalanobis2, nearest_neighbour
from fleet_env.slam import compiled as _core
from fleet_env.geometry import wrap_angle
from fleet_env.slam.models import (
    CarLikeModel,
    MotionModel,
    SensorLimits,
    inverse_observation_jacobians,
    inverse_observe,
    observe,
    observe_with_jacobian,
)
from fleet_env.slam.prediction import OdometryIncrement, apply_increment, predict_steps
from fleet_env.slam.tentative import MoverRejection, TentativeTracks

__all__ = ["EKFSLAM", "MAX_LANDMARK_ID", "MAX_RANGE", "UpdateInfo"]

Association = Literal["known", "nearest"]
Backend = Literal["compiled", "numpy"]

# plain ints of ObsStatus for the hot path (enum attribute access costs microseconds)
_ASSOCIATED, _NEW, _AMBIGUOUS, _INVALID, _OUT_OF_VIEW, _TENTATIVE = (int(s) for s in ObsStatus)
#: Largest range [m] an observation may have: rows beyond it are INVALID (like NaN or range <= 0),
#: since a range of 1e200 would square to inf in the new landmark's covariance ``G_z R G_zᵀ``.
MAX_RANGE = 1e6
#: Largest landmark id (ids are stored as int64, and −1 means "no landmark").
MAX_LANDMARK_ID = int(np.iinfo(np.int64).max)
_SYMMETRISE_EVERY = 16  # updates between explicit ½(P + Pᵀ) passes
_PAIR = np.arange(2)  # offsets of a landmark's (x, y) in the state


def _all_finite(*arrays: np.ndarray) -> bool:
    """True if every entry of every array is finite."""
    return all(bool(np.isfinite(a).all()) for a in arrays)


@functools.lru_cache(maxsize=8)
def _joint_blocks(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Fancy index of the N joint (vehicle, landmark i) 5 × 5 covariance blocks."""
    idx = np.empty((N, 5), dtype=np.int64)
    idx[:, :3] = np.arange(3)
    idx[:, 3:] = 3 + 2 * np.arange(N)[:, None] + _PAIR
    return idx[:, :, None], idx[:, None, :]


@functools.lru_cache(maxsize=64)
def _landmark_blocks(k: int) -> np.ndarray:
    """Flat indices of the k landmark 2 × 2 blocks ``H_m`` in the stacked (2k, 3 + 2k) ``H``."""
    a, i, j = np.meshgrid(np.arange(k), _PAIR, _PAIR, indexing="ij")
    return ((2 * a + i) * (3 + 2 * k) + 3 + 2 * a + j).ravel()


@dataclass(frozen=True)
class UpdateInfo:
    """Diagnostics of one :meth:`EKFSLAM.update` call.

    Attributes
    ----------
    status : ndarray of int8, shape (k,)
        :class:`~fleet_env.slam.association.ObsStatus` of each observation of the scan.
    landmark_id : ndarray of int64, shape (k,)
        Landmark each observation updated or created, −1 otherwise.
    nis : ndarray, shape (n_associated,)
        ``νᵀ S⁻¹ ν`` of each associated observation with its own 2 × 2 ``S`` (χ²₂ if consistent),
        in the order of the scan.
    joint_nis : float
        NIS of the stacked innovation of the scan (χ² with ``2 n_associated`` dof), 0 if none.
    n_pruned : int
        Tentative landmarks deleted after this scan.
    """

    status: np.ndarray
    landmark_id: np.ndarray
    nis: np.ndarray
    joint_nis: float = 0.0
    n_pruned: int = 0

    def count(self, status: ObsStatus) -> int:
        """Number of observations with ``status``."""
        return int(np.count_nonzero(self.status == status))

    @property
    def n_associated(self) -> int:
        return self.count(_ASSOCIATED)

    @property
    def n_new(self) -> int:
        return self.count(_NEW)

    @property
    def n_rejected(self) -> int:
        """Observations not used: ambiguous, invalid, out of view or held as tentative."""
        return self.status.size - self.n_associated - self.n_new


@dataclass
class _Landmarks:
    """Book-keeping per landmark slot (parallel to the state), grown with the state: one
    (3, capacity) int64 table (the compiled core's ``lm``) with rows ids, hits, visits."""

    table: np.ndarray = field(default_factory=lambda: np.zeros((3, 0), dtype=np.int64))

    @property
    def ids(self) -> np.ndarray:
        return self.table[_core.IDS]

    @property
    def hits(self) -> np.ndarray:
        return self.table[_core.HITS]

    @property
    def visits(self) -> np.ndarray:
        return self.table[_core.VISITS]

    def resize(self, capacity: int) -> None:
        new = np.zeros((3, capacity), dtype=np.int64)
        old = self.table[:, :capacity]
        new[:, : old.shape[1]] = old
        self.table = new


class EKFSLAM:
    """Extended-Kalman-filter SLAM for one vehicle with point landmarks, SPEC §5.

    Parameters
    ----------
    motion : MotionModel
        Process model, e.g. ``UnicycleModel()`` (``u = (v [m/s], ω [rad/s])``) or
        ``CarLikeModel(...)`` (``u = (v_e [m/s], α [rad])``).
    x0 : array_like, shape (3,)
        Initial pose ``[x [m], y [m], φ [rad]]`` of the tracked point.
    P0 : array_like, shape (3, 3)
        Initial pose covariance (PSD; zeros define the map frame by the start pose).
    Q : array_like, shape (2, 2)
        Covariance of one odometry input sample ``u`` (SPEC §5.1 ``Q_u``).
    R : array_like, shape (2, 2)
        Covariance of one (range [m], bearing [rad]) observation (positive definite).
    association : {"known", "nearest"}
        ``"known"``: :meth:`update` takes landmark ids. ``"nearest"``: χ²-gated nearest neighbour
        with one-to-one assignment and tentative-landmark pruning (SPEC §5.4).
    bearing_offset : float
        ``β0`` [rad] of SPEC §5.2. 0: bearing 0 straight ahead, positive counter-clockwise.
    sensor : SensorLimits
        Observations outside are dropped (counted as OUT_OF_VIEW); also defines the "visits" of
        tentative landmarks.
    gates : AssociationConfig
        χ² gates and the tentative-landmark rule (used with ``"nearest"``).
    model_noise : array_like, shape (3, 3), optional
        Additive process noise ``Q_f`` per second in the vehicle frame (forward [m], left [m],
        heading [rad]); step k adds ``R₃(φ) Q_f R₃(φ)ᵀ T_k``.
    invalid : {"drop", "raise"}
        What :meth:`update` does with a row that is NaN/inf or has range <= 0: drop and count it
        (status INVALID), or raise ``ValueError``.
    capacity : int
        Initial number of landmark slots to allocate.
    backend : {"compiled", "numpy"}
        ``"compiled"``: the numba core :mod:`fleet_env.slam.compiled` (motion models other than
        :class:`UnicycleModel` and :class:`CarLikeModel` are predicted by numpy);
        ``"numpy"``: the vectorised reference. Same API, validation and results to rounding.
    mover_rejection : MoverRejection, optional
        The track-and-reject rule of :mod:`fleet_env.slam.tentative` (``"nearest"`` only): a new
        feature is mapped only after ``confirm_sightings`` sightings at a consistent world
        position; one that drifts is rejected as a moving object. ``None`` (default): every
        new feature is mapped at once (SPEC §5.4).

    Attributes
    ----------
    pose, pose_cov : ndarray
        Estimated pose (3,) of the tracked point and its covariance (3, 3).
    landmarks, landmark_ids, landmark_covs : ndarray
        Map (N, 2) [m], ids (N,), marginal covariances (N, 2, 2).
    last_update : UpdateInfo or None
        Diagnostics of the latest :meth:`update` (status per observation, NIS, counts).
    tentative : TentativeTracks or None
        The track-and-reject rule's tracks and counts (``n_promoted``, ``n_rejected``).

    Examples
    --------
    >>> import numpy as np
    >>> from fleet_env.slam import EKFSLAM, UnicycleModel
    >>> slam = EKFSLAM(motion=UnicycleModel(), x0=np.zeros(3), P0=np.zeros((3, 3)),
    ...                Q=np.diag([0.02**2, 0.01**2]), R=np.diag([0.05**2, 0.02**2]))
    >>> slam.predict(np.array([0.5, 0.0]), dt=0.1)
    >>> info = slam.update(np.array([[2.0, 0.1]]), ids=np.array([7]))
    >>> slam.landmark_ids.tolist(), info.n_new
    ([7], 1)

    Notes
    -----
    Bad input never reaches the state: malformed arguments (wrong shapes, non-finite inputs,
    negative ``dt``, ids in ``"nearest"`` mode, duplicate ids, ids outside
    ``[0, MAX_LANDMARK_ID]``) raise ``ValueError``; invalid (NaN/inf, range <= 0 or
    > :data:`MAX_RANGE`) or out-of-view observation rows are dropped and counted in
    :attr:`last_update`. Finite but absurd inputs (``u = 1e200``, ``dt = 1e300``) are caught by
    their result: a prediction, correction or new landmark is computed into temporaries and
    committed only if finite, else ``ValueError`` names the input and the filter keeps its
    state (a failing new landmark raises after the scan's correction was committed).
    """

    def __init__(
        self,
        *,
        motion: MotionModel,
        x0: np.ndarray,
        P0: np.ndarray,
        Q: np.ndarray,
        R: np.ndarray,
        association: Association = "known",
        bearing_offset: float = 0.0,
        sensor: SensorLimits | None = None,
        gates: AssociationConfig | None = None,
        model_noise: np.ndarray | None = None,
        invalid: Literal["drop", "raise"] = "drop",
        capacity: int = 32,
        backend: Backend = "compiled",
        mover_rejection: MoverRejection | None = None,
    ) -> None:
        check_instance("motion", motion, MotionModel)
        check_choice("association", association, ("known", "nearest"))
        check_choice("invalid", invalid, ("drop", "raise"))
        check_choice("backend", backend, ("compiled", "numpy"))
        if sensor is not None:
            check_instance("sensor", sensor, SensorLimits)
        if gates is not None:
            check_instance("gates", gates, AssociationConfig)
        check_count("capacity", capacity, 1)
        if mover_rejection is not None:
            check_instance("mover_rejection", mover_rejection, MoverRejection)
            if association != "nearest":
                raise ValueError("invalid mover_rejection: needs association='nearest'")
        self.tentative = None if mover_rejection is None else TentativeTracks(mover_rejection)
        self.motion = motion
        self.association: Association = association
        self.bearing_offset = check_number("bearing_offset", bearing_offset)
        self.sensor = sensor if sensor is not None else SensorLimits()
        self.gates = gates if gates is not None else AssociationConfig()
        self.invalid = invalid
        self.Q = check_covariance("Q", Q, 2)
        self.R = check_covariance("R", R, 2, definite=True)
        self.Q_f = None if model_noise is None else check_covariance("model_noise", model_noise, 3)
        x0 = check_array("x0", x0, (3,))
        P0 = check_covariance("P0", P0, 3)
        dim = 3 + 2 * int(capacity)
        self._x = np.zeros(dim)
        self._P = np.zeros((dim, dim))
        self._work = np.empty(dim * dim)  # scratch for the rank-2k covariance update
        self._meta = np.array([3, 0, 0], dtype=np.int64)  # n, n_updates, next_id (compiled core's meta)
        self._x[:3] = x0
        self._x[2] = wrap_angle(x0[2])
        self._P[:3, :3] = P0
        self._lm = _Landmarks()
        self._lm.resize(int(capacity))
        self._slot: dict[int, int] = {}
        self._pending = np.zeros(2)  # displacement Δp whose transform I + W(Δp) e_φᵀ P_vm still owes
        self.last_update: UpdateInfo | None = None
        self._R_cache: dict[int, np.ndarray] = {}
        self.backend: Backend = backend
        self._model = _core.model_params(motion) if backend == "compiled" else None
        # |u[1]| above which predict() runs the model's own input check (car: the steering bound)
        self._max_input_1 = motion.max_steer if isinstance(motion, CarLikeModel) else math.inf
        self._one_step = (np.zeros((1, 2)), np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3, 3)))
        self._Q_f = np.zeros((3, 3)) if self.Q_f is None else self.Q_f
        self._sensor = np.array([self.sensor.min_range, self.sensor.max_range, self.sensor.half_fov],
                                dtype=np.float64)
        g = self.gates
        self._gates = np.array([g.accept_gate, g.new_gate, g.probation_scans, g.min_hits], dtype=np.float64)

    # scalars kept in the int64 array ``_meta`` that the compiled core updates in place
    @property
    def _n(self) -> int:
        return int(self._meta[0])

    @_n.setter
    def _n(self, value: int) -> None:
        self._meta[0] = value

    @property
    def _n_updates(self) -> int:
        return int(self._meta[1])

    @_n_updates.setter
    def _n_updates(self, value: int) -> None:
        self._meta[1] = value

    @property
    def _next_id(self) -> int:
        return int(self._meta[2])

    @_next_id.setter
    def _next_id(self, value: int) -> None:
        self._meta[2] = value

    # ------------------------------------------------------------------ public state
    @property
    def pose(self) -> np.ndarray:
        """Estimated pose ``[x [m], y [m], φ [rad]]`` of the tracked point, shape (3,)."""
        return self._x[:3].copy()

    @property
    def pose_cov(self) -> np.ndarray:
        """Pose covariance ``P_vv``, shape (3, 3)."""
        return self._P[:3, :3].copy()

    @property
    def n_landmarks(self) -> int:
        return (self._n - 3) // 2

    @property
    def landmarks(self) -> np.ndarray:
        """Estimated landmark positions [m], shape (N, 2), in the order of :attr:`landmark_ids`."""
        return self._x[3 : self._n].reshape(-1, 2).copy()

    @property
    def landmark_ids(self) -> np.ndarray:
        """Landmark ids, shape (N,): the given ids (``"known"``) or creation counters (``"nearest"``)."""
        return self._lm.ids[: self.n_landmarks].copy()

    @property
    def landmark_hits(self) -> np.ndarray:
        """Number of scans in which each landmark was observed (creation included), shape (N,)."""
        return self._lm.hits[: self.n_landmarks].copy()

    @property
    def landmark_covs(self) -> np.ndarray:
        """Marginal covariance of each landmark, shape (N, 2, 2)."""
        idx = 3 + 2 * np.arange(self.n_landmarks)
        blk = idx[:, None] + np.arange(2)
        return self._P[blk[:, :, None], blk[:, None, :]]

    @property
    def state(self) -> np.ndarray:
        """Full state vector, shape (D,)."""
        return self._x[: self._n].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Full covariance, shape (D, D)."""
        self._flush()
        return self._P[: self._n, : self._n].copy()

    # ------------------------------------------------------------------ prediction
    def predict(self, u: np.ndarray, dt: float) -> None:
        """Predict one odometry step, SPEC §5.1 / thesis (3.46) corrected.

        Parameters
        ----------
        u : array_like, shape (2,)
            Odometry input of the motion model.
        dt : float
            Step [s], >= 0.
        """
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (2,):
            raise ValueError(f"u must have shape (2,), got {u.shape}")
        if self._model is None or np.ndim(dt) != 0:
            self.predict_many(u[None], dt)
            return
        # the compiled path with scalar checks; anything suspicious goes to the full checks
        T = float(dt)
        if not (math.isfinite(T) and T >= 0.0):
            raise ValueError("dt must be finite and >= 0")
        u0, u1 = u.tolist()
        if not (math.isfinite(u0) and math.isfinite(u1) and abs(u1) <= self._max_input_1):
            self.motion.check_input(u)
        buf = self._one_step
        buf[0][0] = u
        buf[1][0] = T
        if _core.predict_steps(self._model, self._x, self._P, self._pending, buf[0], buf[1], self.Q, self._Q_f,
                               buf[2], buf[3]) >= 0:
            raise ValueError(f"predict: step 0 with u = {u.tolist()}, dt = {T!r} s makes the pose or its "
                             f"covariance non-finite; the filter is unchanged")

    def predict_many(self, u: np.ndarray, dt: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predict n odometry steps at once (same result as n calls of :meth:`predict`).

        Parameters
        ----------
        u : array_like, shape (n, 2)
            Inputs, ``u[k]`` held over step k.
        dt : float or array_like, shape (n,)
            Step lengths [s], >= 0.

        Returns
        -------
        poses : ndarray, shape (n, 3)
            Predicted pose after each step.
        covs : ndarray, shape (n, 3, 3)
            Pose covariance after each step.
        """
        u = np.asarray(u, dtype=np.float64)
        if u.ndim != 2 or u.shape[1] != 2:
            raise ValueError(f"u must have shape (n, 2), got {u.shape}")
        dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), u.shape[:1])
        if not np.all(np.isfinite(dt)) or np.any(dt < 0.0):
            raise ValueError("dt must be finite and >= 0")
        self.motion.check_input(u)
        if u.shape[0] == 0:
            return np.zeros((0, 3)), np.zeros((0, 3, 3))
        if self._model is not None:
            poses, covs = np.empty((u.shape[0], 3)), np.empty((u.shape[0], 3, 3))
            k = _core.predict_steps(self._model, self._x, self._P, self._pending, np.ascontiguousarray(u),
                                    np.ascontiguousarray(dt), self.Q, self._Q_f, poses, covs)
            if k >= 0:
                raise ValueError(f"predict: step {k} with u = {u[k].tolist()}, dt = {float(dt[k])!r} s makes "
                                 f"the pose or its covariance non-finite; the filter is unchanged")
            return poses, covs
        with np.errstate(over="ignore", invalid="ignore"):
            poses, covs, displacement = predict_steps(self.motion, self._x[:3], self._P[:3, :3], u, dt, self.Q,
                                                      self.Q_f)
        if not _all_finite(poses, covs, displacement):
            k = int(np.argmin(np.isfinite(poses).all(axis=1) & np.isfinite(covs).all(axis=(1, 2))))
            raise ValueError(f"predict: step {k} with u = {u[k].tolist()}, dt = {float(dt[k])!r} s makes the "
                             f"pose or its covariance non-finite; the filter is unchanged")
        self._commit_prediction(poses[-1], covs[-1], displacement)
        return poses, covs

    def predict_increment(self, increment: OdometryIncrement) -> tuple[np.ndarray, np.ndarray]:
        """Apply pre-integrated odometry (:func:`fleet_env.slam.prediction.preintegrate` with this
        filter's ``motion``, ``Q`` and ``model_noise``), O(1); same result as :meth:`predict_many`.

        Parameters
        ----------
        increment : OdometryIncrement
            One block: ``poses`` (n, 3), ``covs`` (n, 3, 3), n >= 1.

        Returns
        -------
        poses, covs : ndarray, shapes (n, 3) and (n, 3, 3)
            Pose and covariance after each step.
        """
        if self.backend == "compiled":
            inc_poses = np.ascontiguousarray(increment.poses, dtype=np.float64)
            inc_covs = np.ascontiguousarray(increment.covs, dtype=np.float64)
            if inc_poses.ndim != 2 or inc_poses.shape[1] != 3 or inc_covs.shape != inc_poses.shape[:1] + (3, 3):
                raise ValueError(f"increment must hold poses (n, 3) and covs (n, 3, 3), got "
                                 f"{inc_poses.shape} and {inc_covs.shape}")
            poses, covs = np.empty_like(inc_poses), np.empty_like(inc_covs)
            if not _core.apply_increment(self._x, self._P, self._pending, inc_poses, inc_covs, poses, covs):
                raise ValueError("predict_increment: the increment makes the pose or its covariance non-finite; "
                                 "the filter is unchanged")
            return poses, covs
        with np.errstate(over="ignore", invalid="ignore"):
            poses, covs, displacement = apply_increment(self._x[:3], self._P[:3, :3], increment)
        if not _all_finite(poses, covs, displacement):
            raise ValueError("predict_increment: the increment makes the pose or its covariance non-finite; "
                             "the filter is unchanged")
        self._commit_prediction(poses[-1], covs[-1], displacement)
        return poses, covs

    def _commit_prediction(self, pose: np.ndarray, cov: np.ndarray, displacement: np.ndarray) -> None:
        self._x[:3] = pose
        self._P[:3, :3] = cov
        self._pending += displacement

    def _flush(self) -> None:
        """Apply the pending cross-covariance transform ``P_vm ← (I + W(Δp) e_φᵀ) P_vm``, SPEC §5.1."""
        n = self._n
        if n > 3 and np.any(self._pending):
            P = self._P
            dx, dy = self._pending
            P[0, 3:n] -= dy * P[2, 3:n]
            P[1, 3:n] += dx * P[2, 3:n]
            P[3:n, 0] = P[0, 3:n]
            P[3:n, 1] = P[1, 3:n]
        self._pending[:] = 0.0

    # ------------------------------------------------------------------ update
    def update(self, z: np.ndarray, ids: np.ndarray | None = None) -> UpdateInfo:
        """Process one scan: associate, correct (SPEC §5.5), initialise new landmarks (SPEC §5.3).

        Parameters
        ----------
        z : array_like, shape (k, 2)
            Observations (range [m], bearing [rad]); bearings are wrapped to (−π, π] first.
            ``k = 0`` (an empty scan) is allowed.
        ids : array_like of int, shape (k,), optional
            Landmark ids, required with ``association="known"`` and refused otherwise.

        Returns
        -------
        UpdateInfo
            Also stored as :attr:`last_update`.
        """
        z = np.array(z, dtype=np.float64)
        if z.size == 0:
            z = z.reshape(0, 2)
        if z.ndim != 2 or z.shape[1] != 2:
            raise ValueError(f"z must have shape (k, 2), got {z.shape}")
        k = z.shape[0]
        ids_arr = self._check_ids(ids, k)
        if self.backend == "compiled":
            return self._update_compiled(z, ids_arr)
        status, use = self._screen(z)
        self._flush()
        n_old = self.n_landmarks
        if self.association == "known":
            slots = np.array([self._slot.get(i, -1) for i in ids_arr[use].tolist()], dtype=np.int64)
            status[use] = np.where(slots >= 0, _ASSOCIATED, _NEW)
            seen = slots[slots >= 0]
            z_hat, H5 = self._predicted_observations(seen)
        else:
            z_hat, H5 = self._predicted_observations(np.arange(n_old))
            slots, status[use] = nearest_neighbour(self._gating_distances(z[use], z_hat, H5, n_old), self.gates)
            seen = slots[slots >= 0]
            z_hat, H5 = z_hat[seen], H5[seen]
        assoc = use[slots >= 0]
        nis, joint = self._correct(z[assoc], seen, z_hat, H5)
        landmark_id = np.full(k, -1, dtype=np.int64)
        landmark_id[assoc] = self._lm.ids[seen]
        self._lm.hits[seen] += 1

        new = use[status[use] == _NEW]
        if self.tentative is not None:
            new = new[:0]  # the rule decides after the pruning, as the compiled core (hold_new)
        if self.association == "known":
            new_ids = ids_arr[new]
        else:
            new_ids = self._next_id + np.arange(new.size, dtype=np.int64)
            self._next_id += new.size
        self._augment(z[new], new_ids)
        landmark_id[new] = new_ids

        n_pruned = 0
        if self.association == "nearest" and self.gates.prunes:
            n_pruned = self._manage_tentative(n_old, seen)
        if self.tentative is not None:
            self._promote(z, status, landmark_id)
        info = UpdateInfo(status=status, landmark_id=landmark_id, nis=nis, joint_nis=joint, n_pruned=n_pruned)
        self.last_update = info
        return info

    def _update_compiled(self, z: np.ndarray, ids: np.ndarray) -> UpdateInfo:
        """:meth:`update` by the compiled core (same screening, association, correction, map)."""
        k = z.shape[0]
        if self.invalid == "raise":
            self._refuse_invalid(z, self._valid_rows(z))
        self._reserve(2 * k)
        status = np.empty(k, dtype=np.int8)
        landmark_id = np.empty(k, dtype=np.int64)
        nis = np.empty(k)
        code, n_nis, joint, n_pruned = _core.update(
            self._x, self._P, self._work, self._lm.table, self._pending, self._meta, z, ids,
            self.association == "known", self.R, self._sensor, self._gates, self.bearing_offset, False,
            self.tentative is not None, status, landmark_id, nis)
        if code == _core.BAD_CORRECTION:
            raise ValueError(f"update: the observations z = {z[status == _ASSOCIATED].tolist()} make the "
                             f"state or covariance non-finite; the filter is unchanged")
        if code == _core.BAD_LANDMARK:
            raise ValueError(f"update: new landmarks from z = {z[status == _NEW].tolist()} would have a "
                             f"non-finite position or covariance; none was added")
        if code != _core.OK:  # NO_ROOM: _reserve above makes room for every row
            raise RuntimeError(f"compiled update refused the call (code {code})")
        if self.tentative is not None:
            self._promote(z, status, landmark_id)
        info = UpdateInfo(status=status, landmark_id=landmark_id, nis=nis[:n_nis].copy(), joint_nis=float(joint),
                          n_pruned=int(n_pruned))
        self.last_update = info
        return info

    def _promote(self, z: np.ndarray, status: np.ndarray, landmark_id: np.ndarray) -> None:
        """The track-and-reject rule over the scan's new-feature rows of ``z`` (bearings
        wrapped): map those it promotes (status NEW), hold the rest (TENTATIVE), in place."""
        new = np.flatnonzero(status == _NEW)
        promote = self.tentative.screen(z[new], self._x[:3], self.R, self.bearing_offset)
        status[new[~promote]] = _TENTATIVE
        rows = new[promote]
        ids = self._next_id + np.arange(rows.size, dtype=np.int64)
        self._next_id += rows.size
        self._augment(z[rows], ids)
        landmark_id[rows] = ids

    @staticmethod
    def _valid_rows(z: np.ndarray) -> np.ndarray:
        """Mask (k,) of the valid rows of ``z``: finite, range in (0, MAX_RANGE]."""
        return np.isfinite(z).all(axis=1) & (z[:, 0] > 0.0) & (z[:, 0] <= MAX_RANGE)

    @staticmethod
    def _refuse_invalid(z: np.ndarray, valid: np.ndarray) -> None:
        """``ValueError`` naming the invalid rows of ``z`` (``invalid="raise"``), if any."""
        if not valid.all():
            raise ValueError(f"z has {int((~valid).sum())} rows that are not finite or have range <= 0 "
                             f"or > MAX_RANGE = {MAX_RANGE:g} m (first: {z[~valid][0].tolist()})")

    def _screen(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mark invalid and out-of-view rows of ``z`` (k, 2), wrapping the bearings in place.

        Returns the status array (k,) (INVALID / OUT_OF_VIEW set, the rest to be decided) and the
        indices of the usable rows.
        """
        valid = self._valid_rows(z)
        status = np.where(valid, _AMBIGUOUS, _INVALID).astype(np.int8)
        if not valid.all():
            if self.invalid == "raise":
                self._refuse_invalid(z, valid)
            z[~valid] = 0.0  # keep the arithmetic below finite; these rows are never used
        z[:, 1] = wrap_angle(z[:, 1])
        in_view = valid & self.sensor.contains(z)
        status[valid & ~in_view] = _OUT_OF_VIEW
        return status, np.flatnonzero(in_view)

    def _check_ids(self, ids: np.ndarray | None, k: int) -> np.ndarray:
        """Validated ids (k,) int64 for ``"known"``; an empty array for ``"nearest"``."""
        if self.association == "nearest":
            if ids is not None:
                raise ValueError("ids are only accepted with association='known'")
            return np.zeros(0, dtype=np.int64)
        if ids is None:
            raise ValueError("ids are required with association='known'")
        ids_arr = np.asarray(ids)
        if ids_arr.size == 0:
            ids_arr = ids_arr.reshape(0).astype(np.int64)
        if ids_arr.shape != (k,) or not np.issubdtype(ids_arr.dtype, np.integer):
            raise ValueError(f"ids must be an integer array of shape ({k},), got {ids_arr.dtype} {ids_arr.shape}")
        listed = ids_arr.tolist()  # Python ints: exact for any integer dtype, cheap for a scan
        if k and (min(listed) < 0 or max(listed) > MAX_LANDMARK_ID):
            bad = next(i for i in listed if i < 0 or i > MAX_LANDMARK_ID)
            raise ValueError(f"ids must lie in [0, MAX_LANDMARK_ID = {MAX_LANDMARK_ID}] (stored as int64, "
                             f"-1 means no landmark), got {int(bad)}")
        if len(set(listed)) != k:
            raise ValueError("ids must be unique within a scan")
        return ids_arr.astype(np.int64)

    def _predicted_observations(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted ``ẑ`` (k, 2) and ``H_i = [H_v, H_m]`` (k, 2, 5) of landmark slots, SPEC §5.2."""
        return observe_with_jacobian(self._x[:3], self._x[3 + 2 * slots[:, None] + _PAIR], self.bearing_offset)

    def _gating_distances(self, z: np.ndarray, z_hat: np.ndarray, H5: np.ndarray, N: int) -> np.ndarray:
        """``D²`` (k, N) of each observation against each landmark with its marginal ``S``, SPEC §5.4 step 1.

        ``S_i = H_i B_i H_iᵀ + R`` with ``B_i`` the 5 × 5 covariance of (vehicle, landmark i).
        """
        if N == 0 or z.shape[0] == 0:
            return np.full((z.shape[0], N), np.inf)
        B = self._P[_joint_blocks(N)]  # (N, 5, 5)
        S = H5 @ B @ H5.transpose(0, 2, 1) + self.R
        nu = z[:, None, :] - z_hat[None, :, :]
        nu[..., 1] = wrap_angle(nu[..., 1])
        return mahalanobis2(nu, S[None])

    def _correct(self, z: np.ndarray, slots: np.ndarray, z_hat: np.ndarray, H5: np.ndarray) -> tuple[np.ndarray, float]:
        """Stacked EKF update with the Joseph form, SPEC §5.5 / thesis (3.28)–(3.32) corrected.

        ``H`` (2k × D) has non-zeros only in the vehicle columns and the k landmark column pairs.
        With ``U = P Hᵀ``, ``S = H P Hᵀ + R``, ``K = U S⁻¹`` (``np.linalg.solve``), the Joseph form
        ``(I − KH) P (I − KH)ᵀ + K R Kᵀ`` equals ``P − K Uᵀ − U Kᵀ + K S Kᵀ = P − (K Vᵀ + V Kᵀ)``
        with ``V = U − ½ K S``: one rank-2k update, O(D² k), symmetric up to the GEMM's summation
        order and re-symmetrised every ``_SYMMETRISE_EVERY`` updates.
        ``z_hat`` (k, 2) and ``H5`` (k, 2, 5) are the predicted observations of ``slots``.
        Returns the per-observation NIS (k,) and the stacked NIS.
        """
        k = z.shape[0]
        if k == 0:
            return np.zeros(0), 0.0
        n = self._n
        P, x = self._P[:n, :n], self._x[:n]
        cols = np.concatenate([np.arange(3), (3 + 2 * slots[:, None] + _PAIR).ravel()])
        H = np.zeros((2 * k, 3 + 2 * k))  # H restricted to its non-zero columns `cols`
        H[:, :3] = H5[:, :, :3].reshape(2 * k, 3)
        H.reshape(-1)[_landmark_blocks(k)] = H5[:, :, 3:].ravel()
        U = P[:, cols] @ H.T  # P Hᵀ, (D, 2k)
        S = H @ U[cols] + self._stacked_R(k)
        S = 0.5 * (S + S.T)
        nu = z - z_hat
        # SPEC §5.2: wrap the bearing innovation.
        nu[:, 1] = wrap_angle(nu[:, 1])
        nu = nu.ravel()
        with np.errstate(over="ignore", invalid="ignore"):
            sol = np.linalg.solve(S, np.concatenate([U.T, nu[:, None]], axis=1))  # S⁻¹ [Uᵀ, ν]
            K = sol[:, :n].T
            dx = U @ sol[:, n]  # K ν
            V = U - 0.5 * (K @ S)
            # K Vᵀ + V Kᵀ as one GEMM into a preallocated buffer (no D × D temporaries per scan)
            T = self._work[: n * n].reshape(n, n)
            np.matmul(np.concatenate([K, V], axis=1), np.concatenate([V, K], axis=1).T, out=T)
        if not _all_finite(dx, T):
            raise ValueError(f"update: the observations z = {z.tolist()} make the state or covariance "
                             f"non-finite; the filter is unchanged")
        x += dx
        # SPEC §5.2: wrap the heading after every update.
        x[2] = wrap_angle(x[2])
        P -= T
        self._n_updates += 1
        if self._n_updates % _SYMMETRISE_EVERY == 0:
            # SPEC §5.5 P ← ½(P + Pᵀ); the GEMM leaves P symmetric only to its summation order
            P[...] = 0.5 * (P + P.T)
        a = np.arange(k)
        nis = mahalanobis2(nu.reshape(k, 2), S.reshape(k, 2, k, 2)[a, :, a, :])
        return nis, float(nu @ sol[:, n])

    def _stacked_R(self, k: int) -> np.ndarray:
        """Block-diagonal ``diag(R, …, R)`` (2k, 2k), cached per k."""
        R_blk = self._R_cache.get(k)
        if R_blk is None:
            R_blk = self._R_cache[k] = np.kron(np.eye(k), self.R)
        return R_blk

    # ------------------------------------------------------------------ map management
    def _reserve(self, n_new: int) -> None:
        """Make room for ``n_new`` more state entries, doubling the capacity when needed."""
        need = self._n + n_new
        cap = self._x.size
        if need <= cap:
            return
        new_cap = max(2 * cap - 3, need)
        x = np.zeros(new_cap)
        P = np.zeros((new_cap, new_cap))
        x[: self._n] = self._x[: self._n]
        P[: self._n, : self._n] = self._P[: self._n, : self._n]
        self._x, self._P = x, P
        self._work = np.empty(new_cap * new_cap)
        self._lm.resize((new_cap - 3) // 2)

    def _augment(self, z: np.ndarray, ids: np.ndarray) -> None:
        """Append landmarks ``g(x_v, z)`` with full cross-covariance, SPEC §5.3."""
        k = z.shape[0]
        if k == 0:
            return
        n, x_v = self._n, self._x[:3]
        with np.errstate(over="ignore", invalid="ignore"):
            G_v, G_z = inverse_observation_jacobians(x_v, z, self.bearing_offset)
            G_v = G_v.reshape(2 * k, 3)
            rows = G_v @ self._P[:3, :n]  # P_{m,x} = G_v P_{v,x}, (2k, D)
            block = rows[:, :3] @ G_v.T
            block[np.arange(2 * k)[:, None] // 2 == np.arange(2 * k)[None, :] // 2] += (
                G_z @ self.R @ G_z.transpose(0, 2, 1)
            ).ravel()
            m = inverse_observe(x_v, z, self.bearing_offset).ravel()
        if not _all_finite(rows, block, m):
            raise ValueError(f"update: new landmarks from z = {z.tolist()} would have a non-finite "
                             f"position or covariance; none was added")
        self._reserve(2 * k)
        P, x = self._P, self._x
        P[n : n + 2 * k, :n] = rows
        P[:n, n : n + 2 * k] = rows.T
        P[n : n + 2 * k, n : n + 2 * k] = 0.5 * (block + block.T)
        x[n : n + 2 * k] = m
        first = self.n_landmarks
        slots = first + np.arange(k)
        self._lm.ids[slots] = ids
        self._lm.hits[slots] = 1
        self._lm.visits[slots] = 1
        self._slot.update(zip(ids.tolist(), slots.tolist()))
        self._n = n + 2 * k

    def _manage_tentative(self, n_old: int, seen: np.ndarray) -> int:
        """Count visits of tentative landmarks and delete those that fail probation, SPEC §5.4 step 6."""
        gates = self.gates
        lm = self._lm
        old = np.arange(n_old)
        tentative = old[lm.hits[:n_old] < gates.min_hits]
        if tentative.size == 0:
            return 0
        m = self._x[3 + 2 * tentative[:, None] + _PAIR]
        visible = self.sensor.contains(observe(self._x[:3], m, self.bearing_offset))
        visible |= np.isin(tentative, seen)
        lm.visits[tentative[visible]] += 1
        failed = tentative[(lm.visits[tentative] >= gates.probation_scans) & (lm.hits[tentative] < gates.min_hits)]
        for slot in np.sort(failed)[::-1].tolist():
            self._remove(slot)
        return int(failed.size)

    def _remove(self, slot: int) -> None:
        """Delete landmark ``slot`` (marginalise it out) by moving the last landmark into its place."""
        n, P, x, lm = self._n, self._P, self._x, self._lm
        last = self.n_landmarks - 1
        del self._slot[int(lm.ids[slot])]
        if slot != last:
            s, t = 3 + 2 * slot, 3 + 2 * last
            x[s : s + 2] = x[t : t + 2]
            P[s : s + 2, :n] = P[t : t + 2, :n]
            P[:n, s : s + 2] = P[:n, t : t + 2]
            for arr in (lm.ids, lm.hits, lm.visits):
                arr[slot] = arr[last]
            self._slot[int(lm.ids[slot])] = slot
        self._n = n - 2
