"""Data association for range–bearing EKF-SLAM, SPEC §5.4 (thesis §3.3.5 does not specify one).

Nearest neighbour with two χ² gates on the Mahalanobis distance ``D² = νᵀ S⁻¹ ν`` (2 dof):
accept below ``accept_gate`` (χ²₂(0.99) = 9.21), declare a new landmark above ``new_gate``
(χ²₂(0.999) = 13.82), discard in between; within a scan each landmark takes at most one
observation (greedy by D²).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from fleet_env.validation import check_count, check_positive

__all__ = ["AssociationConfig", "ObsStatus", "greedy_assign", "mahalanobis2", "nearest_neighbour"]


class ObsStatus(IntEnum):
    """What the filter did with one observation of a scan."""

    ASSOCIATED = 0  #: used in the update
    NEW = 1  #: initialised a landmark
    AMBIGUOUS = 2  #: between the gates, or its best landmark was taken by a closer observation
    INVALID = 3  #: NaN/inf, or range <= 0
    OUT_OF_VIEW = 4  #: outside the sensor limits (range or field of view)
    TENTATIVE = 5  #: a new feature held outside the map by the track-and-reject rule (fleet_env.slam.tentative)


@dataclass(frozen=True, kw_only=True)
class AssociationConfig:
    """Gates of nearest-neighbour association and the tentative-landmark rule, SPEC §5.4.

    Parameters
    ----------
    accept_gate : float
        Accept the nearest landmark if ``D² < accept_gate`` (default χ²₂(0.99) = 9.21).
    new_gate : float
        Declare a new landmark if the smallest ``D² > new_gate`` (default χ²₂(0.999) = 13.82).
    probation_scans : int
        A new landmark is tentative for its first ``probation_scans`` visits (scans in which it
        is predicted inside the sensor limits, the creating scan included); 0 disables pruning.
    min_hits : int
        A tentative landmark observed fewer than ``min_hits`` times (creation included) by the
        end of its probation is deleted from the state (exact Gaussian marginalisation).
    """

    accept_gate: float = 9.21
    new_gate: float = 13.82
    probation_scans: int = 5
    min_hits: int = 2

    def __post_init__(self) -> None:
        check_positive("accept_gate", self.accept_gate)
        check_positive("new_gate", self.new_gate)
        if self.new_gate < self.accept_gate:
            raise ValueError(f"new_gate must be >= accept_gate, got {self.new_gate} < {self.accept_gate}")
        check_count("probation_scans", self.probation_scans)
        check_count("min_hits", self.min_hits)

    @property
    def prunes(self) -> bool:
        """Whether tentative landmarks can be deleted."""
        return self.probation_scans > 0 and self.min_hits > 1


def mahalanobis2(nu: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance ``νᵀ S⁻¹ ν`` (...,) of 2-vectors ``ν`` (..., 2) under ``S`` (..., 2, 2).

    The 2 × 2 system is solved in closed form (Cramer's rule), which is exact and cheap here.
    """
    det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    a, b = nu[..., 0], nu[..., 1]
    return (S[..., 1, 1] * a * a - (S[..., 0, 1] + S[..., 1, 0]) * a * b + S[..., 0, 0] * b * b) / det


def greedy_assign(D2: np.ndarray, gate: float) -> np.ndarray:
    """One-to-one assignment by increasing ``D²`` among pairs below ``gate``.

    Parameters
    ----------
    D2 : ndarray, shape (k, N)
        Distances between k observations and N landmarks.
    gate : float
        Pairs with ``D² >= gate`` are never assigned.

    Returns
    -------
    ndarray of int, shape (k,)
        Landmark index for each observation, −1 if none.
    """
    assignment = np.full(D2.shape[0], -1, dtype=np.int64)
    obs, lms = np.nonzero(D2 < gate)
    if obs.size == 0:
        return assignment
    order = np.argsort(D2[obs, lms], kind="stable")
    taken: set[int] = set()
    for o, m in zip(obs[order].tolist(), lms[order].tolist()):  # only gated pairs: a few per scan
        if assignment[o] < 0 and m not in taken:
            assignment[o] = m
            taken.add(m)
    return assignment


def nearest_neighbour(D2: np.ndarray, config: AssociationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour association with χ² gates, SPEC §5.4 steps 1–5.

    Parameters
    ----------
    D2 : ndarray, shape (k, N)
        ``D²`` of every observation against every mapped landmark (N may be 0).
    config : AssociationConfig
        Gates.

    Returns
    -------
    assignment : ndarray of int, shape (k,)
        Landmark index per observation, −1 if not associated.
    status : ndarray of int, shape (k,)
        :class:`ObsStatus` code: ASSOCIATED, NEW or AMBIGUOUS.
    """
    k = D2.shape[0]
    assignment = greedy_assign(D2, config.accept_gate)
    d2_min = D2.min(axis=1) if D2.shape[1] else np.full(k, np.inf)
    status = np.full(k, int(ObsStatus.AMBIGUOUS), dtype=np.int8)
    status[d2_min > config.new_gate] = int(ObsStatus.NEW)
    status[assignment >= 0] = int(ObsStatus.ASSOCIATED)
    return assignment, status
