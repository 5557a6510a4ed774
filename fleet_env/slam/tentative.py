"""Track-and-reject rule for new features: keep moving objects out of the map (issue 13 item 5).

With nearest-neighbour association (SPEC §5.4) an observation far from every mapped landmark
starts a landmark. With :class:`MoverRejection` it starts a *tentative track* instead, kept
outside the EKF state: a short list of the feature's world-frame sightings
``p_i = g(x̂_v, z_i)`` (SPEC §5.3) with the laser's covariances ``C_i = G_z R G_zᵀ``. The
pose term ``G_v P_vv G_vᵀ`` is left out: the pose error changes little over the few seconds of
a track, so it shifts all the sightings alike rather than spreading them, and with it the
test would lose its power as the map-frame uncertainty grows along the path (measured with the
spread test alone: 6 of 20 movers mapped with it, 1 of 20 without). Each scan:

1. every new-feature observation joins the track whose last sighting is nearest, if within
   ``follow_radius`` (greedy one-to-one, :func:`~fleet_env.slam.association.greedy_assign`);
   the others open tracks;
2. a track that took a sighting is tested for a static point, twice: with ``m`` the
   information-weighted mean of its n sightings, the spread ``Σ (p_i − m)ᵀ C_i⁻¹ (p_i − m)``
   is χ² with ``2 (n − 1)`` dof for a static feature; and the velocity ``v̂`` of the weighted
   least-squares line ``p_i = a + v s_i`` (``s_i`` the scan index) is χ²₂ in
   ``v̂ᵀ Cov(v̂)⁻¹ v̂`` (the drift test, the stronger one against a steady mover). If either
   exceeds its ``static_quantile`` quantile the track is *rejected* (moving): it keeps
   following its feature (so the feature's later returns do not open new tracks) and is never
   promoted;
3. a track that passes with ``confirm_sightings`` sightings is *promoted*: the current
   observation initialises the landmark in the EKF (SPEC §5.3, full cross-covariance); the
   earlier sightings only served the decision;
4. a track not seen for ``forget_scans`` scans is dropped.

A mover slower than about ``3 σ / (confirm_sightings · scan period)`` (σ the sighting spread,
~5 cm at 2-3 m range) cannot be told from a landmark within the confirmation window and may be
mapped; the cost of the rule for real landmarks is the delay of ``confirm_sightings`` scans.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from fleet_env.slam.association import greedy_assign
from fleet_env.slam.models import inverse_observation_jacobians, inverse_observe
from fleet_env.validation import check_count, check_positive, check_probability

__all__ = ["MoverRejection", "TentativeTracks"]


@dataclass(frozen=True, kw_only=True)
class MoverRejection:
    """Thresholds of the track-and-reject rule (module docstring).

    Parameters
    ----------
    confirm_sightings : int
        Sightings (scans) a tentative feature needs, at a consistent position, to be mapped
        (8: 1.6 s at the 5 Hz laser of SPEC §5.6).
    follow_radius : float
        Largest distance [m] between a sighting and a track's last sighting for the sighting to
        join it (0.5 m: a mover up to ~2 m/s at 5 Hz, plus noise).
    static_quantile : float
        Quantile of χ²₂₍ₙ₋₁₎ above which a track's spread rejects it as moving (0.999).
    forget_scans : int
        Scans without a sighting after which a track is dropped.
    """

    confirm_sightings: int = 8
    follow_radius: float = 0.5
    static_quantile: float = 0.999
    forget_scans: int = 5

    def __post_init__(self) -> None:
        check_count("confirm_sightings", self.confirm_sightings, 2)
        check_positive("follow_radius", self.follow_radius)
        check_probability("static_quantile", self.static_quantile, allow_zero=False)
        if self.static_quantile >= 1.0:
            raise ValueError(f"invalid static_quantile: must be < 1, got {self.static_quantile}")
        check_count("forget_scans", self.forget_scans, 1)


@functools.lru_cache(maxsize=64)
def _static_gate(quantile: float, dof: int) -> float:
    """``χ²_dof`` quantile (cached: one per track length)."""
    return float(chi2.ppf(quantile, dof))


@dataclass
class _Track:
    positions: list[np.ndarray]  # sightings (2,) [m]; a moving track keeps only its last
    infos: list[np.ndarray]  # their information matrices C_i⁻¹ (2, 2)
    scans: list[int]  # their scan indices
    last_scan: int
    moving: bool = False


@dataclass
class TentativeTracks:
    """The tentative features of one filter and what became of them.

    Attributes
    ----------
    n_promoted : int
        Tracks promoted into the map.
    n_rejected : int
        Tracks rejected as moving.
    """

    config: MoverRejection
    tracks: list[_Track] = field(default_factory=list)
    scan: int = 0
    n_promoted: int = 0
    n_rejected: int = 0

    @property
    def n_tentative(self) -> int:
        """Tracks still undecided."""
        return sum(not t.moving for t in self.tracks)

    def screen(self, z: np.ndarray, x_v: np.ndarray, R: np.ndarray, bearing_offset: float = 0.0) -> np.ndarray:
        """One scan's new-feature observations ``z`` (q, 2) (covariance ``R`` (2, 2) each)
        seen from the estimated pose ``x_v`` (3,); returns the mask (q,) of those to map now."""
        cfg = self.config
        self.scan += 1
        q = z.shape[0]
        promote = np.zeros(q, dtype=bool)
        if q:
            p = inverse_observe(x_v, z, bearing_offset)  # (q, 2)
            G_z = inverse_observation_jacobians(x_v, z, bearing_offset)[1]
            C = G_z @ R @ np.swapaxes(G_z, 1, 2)
            W = np.linalg.inv(C)  # (q, 2, 2) information of each sighting; 2 x 2 and positive definite
            if self.tracks:
                last = np.array([t.positions[-1] for t in self.tracks])
                D2 = np.sum((p[:, None, :] - last[None, :, :]) ** 2, axis=-1)
                assignment = greedy_assign(D2, cfg.follow_radius**2)
            else:
                assignment = np.full(q, -1, dtype=np.int64)
            done: list[int] = []
            for i, j in enumerate(assignment.tolist()):  # a few new features per scan
                if j < 0:
                    self.tracks.append(_Track([p[i]], [W[i]], [self.scan], self.scan))
                    continue
                track = self.tracks[j]
                track.last_scan = self.scan
                if track.moving:
                    track.positions[-1], track.infos[-1] = p[i], W[i]
                    continue
                track.positions.append(p[i])
                track.infos.append(W[i])
                track.scans.append(self.scan)
                if not _is_static(track, cfg.static_quantile):
                    track.moving = True
                    track.positions, track.infos = [p[i]], [W[i]]
                    self.n_rejected += 1
                elif len(track.positions) >= cfg.confirm_sightings:
                    promote[i] = True
                    done.append(j)
                    self.n_promoted += 1
            for j in sorted(done, reverse=True):
                del self.tracks[j]
        self.tracks = [t for t in self.tracks if self.scan - t.last_scan < cfg.forget_scans]
        return promote


def _is_static(track: _Track, quantile: float) -> bool:
    """The spread and drift χ² tests of a track's sightings (module docstring)."""
    P = np.array(track.positions)  # (n, 2)
    W = np.array(track.infos)  # (n, 2, 2)
    mean = np.linalg.solve(W.sum(axis=0), np.einsum("nij,nj->i", W, P))
    d = P - mean
    if float(np.einsum("ni,nij,nj->", d, W, d)) > _static_gate(quantile, 2 * (P.shape[0] - 1)):
        return False
    s = np.array(track.scans, dtype=np.float64)
    s -= s.mean()  # centred times: the line's offset and slope nearly decouple
    if not s.any():
        return True
    # weighted least squares for [a, v] of p_i = a + v s_i: normal matrix A (4, 4), right side b (4,)
    Wp = np.einsum("nij,nj->ni", W, P)
    A = np.block([[W.sum(axis=0), np.einsum("n,nij->ij", s, W)],
                  [np.einsum("n,nij->ij", s, W), np.einsum("n,nij->ij", s * s, W)]])
    b = np.concatenate([Wp.sum(axis=0), s @ Wp])
    cov = np.linalg.inv(A)
    v = (cov @ b)[2:]
    return float(v @ np.linalg.solve(cov[2:, 2:], v)) <= _static_gate(quantile, 2)
