"""The followers' view of the leader: a pose-estimate interface (SPEC §5.6).

Followers never see the leader's true motion; they see a :class:`LeaderEstimate`, one row per
env step. ``"truth"`` localization hands out the true track; ``"ekf_slam"`` plugs the leader's
EKF-SLAM navigation unit in here. Because the leader does not react to the followers, an
episode's whole estimate is computed at reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.scenarios import LeaderTrack


@dataclass(frozen=True)
class LeaderEstimate:
    """Estimated leader motion at env steps k = 0..n_steps (arrays of length n_steps + 1).

    ``position`` is the estimate of the formation centre x_c (rear-axle centre) [m],
    ``heading`` of phi [rad], ``velocity``/``acceleration`` of x_c_dot [m/s] and
    x_c_ddot [m/s^2]. ``position_error`` is ``||x_c - x_c_hat||`` [m] (simulator-side truth,
    reported in ``infos``). ``nees`` and ``map_size`` are NaN/0 without SLAM;
    ``pose_covariance`` (n_steps + 1, 3, 3) is zero without SLAM. ``map_landmarks`` (M, 2)
    holds the final landmark estimates in the order they were first mapped (so the first
    ``map_size[k]`` rows are those mapped by step k), ``true_landmarks`` (M_true, 2) the
    world's landmarks; both are empty without SLAM. ``mapped_movers`` counts the moving
    objects (``slam.moving_landmarks``) the leader's SLAM put into its map (0 without movers).
    """

    position: np.ndarray
    heading: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    position_error: np.ndarray
    nees: np.ndarray
    map_size: np.ndarray
    pose_covariance: np.ndarray
    map_landmarks: np.ndarray
    true_landmarks: np.ndarray
    mapped_movers: int = 0


def truth_estimate(track: LeaderTrack) -> LeaderEstimate:
    """Perfect localization: the estimate is the true track."""
    n = track.n_steps + 1
    return LeaderEstimate(position=track.position, heading=track.heading,
                          velocity=track.velocity, acceleration=track.acceleration,
                          position_error=np.zeros(n), nees=np.full(n, np.nan),
                          map_size=np.zeros(n, dtype=np.int64),
                          pose_covariance=np.zeros((n, 3, 3)), map_landmarks=np.zeros((0, 2)),
                          true_landmarks=np.zeros((0, 2)))
