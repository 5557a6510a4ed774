"""A small read-only picture of one environment's state: what a frame shows, nothing more.

The renderer draws from a :class:`SceneSnapshot`, never from the simulator itself, so drawing
cannot change (or depend on the internals of) the simulation. :func:`snapshot_of` builds one
from the public arrays of :class:`fleet_env.sim.FleetSimulator`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fleet_env.fleet import ABSENT, LIVE
from fleet_env.formation import angular_order, formation_errors, polygon_offsets
from fleet_env.geometry import rotate_by
from fleet_env.world.contact import clearances
from fleet_env.world.geometry import lidar_ranges


@dataclass(frozen=True)
class SceneSnapshot:
    """One environment at one env step (N followers, M landmarks); world frame, SI units.

    Attributes
    ----------
    time : elapsed time [s]; ``step`` : env step index.
    leader_pose : true ``[x_c, y_c, phi]`` of the leader's rear-axle centre [m, m, rad].
    estimate_pose : the followers' estimate of it (what the formation is built around).
    estimate_covariance : (2, 2) position block of the estimate's pose covariance [m^2]
        (zero with truth localization).
    leader_path, estimate_path : (k + 1, 2) true and estimated leader positions so far [m].
    route : (T + 1, 2) the leader's whole path in this scenario [m].
    track_bounds : ``(x_min, x_max, y_min, y_max)`` of the whole scenario's leader path [m].
    followers : (N, 5) ``[x, y, theta, v, omega]``; (x, y) is the CoM / reference point.
    slots : (N, 2) each follower's target [m]: its vertex of the best-fitting desired polygon
        (the rotation-invariant fit of SPEC §7.3 around the estimate, over the live
        followers) or, in a slot formation, its assigned slot (docs/fleet_management.md);
        an absent or failed follower's own position.
    status : (N,) follower statuses (``fleet_env.fleet`` ABSENT / LIVE / FAILED); all LIVE
        without fleet management. ``slot_mode``: the target is a slot formation.
    radius, side, sensing_range : r, L, S_r [m]; ``offset`` d and ``half_axle`` R [m];
        ``wheelbase`` L_w of the leader car [m].
    radius_error_rms, shape_error_rms : RMS over the live followers of ``||p_i - x_c_hat|| - r``
        and of the polygon-fit error (in slot mode: of the distance to the slot) [m];
        ``estimate_error`` : ``||x_c - x_c_hat||`` [m].
    mapped_landmarks : (m_k, 2) landmarks mapped by this step; ``true_landmarks`` (M, 2).
    obstacles : (m, 3) the obstacle discs now ``[x, y, radius]`` (no padding rows), the last
        ``movers`` of them moving (docs/obstacles.md); ``body_radius`` : the followers' body
        disc [m]; ``touching`` : (N,) the followers whose body touches an obstacle;
        ``lidar`` : (N, beams) each follower's lidar ranges [m] (beam j at body angle
        2 pi j / beams; (N, 0) without the lidar).
    """

    time: float
    step: int
    leader_pose: np.ndarray
    estimate_pose: np.ndarray
    estimate_covariance: np.ndarray
    leader_path: np.ndarray
    estimate_path: np.ndarray
    route: np.ndarray
    track_bounds: tuple[float, float, float, float]
    followers: np.ndarray
    slots: np.ndarray
    radius: float
    side: float
    sensing_range: float
    offset: float
    half_axle: float
    wheelbase: float
    radius_error_rms: float
    shape_error_rms: float
    estimate_error: float
    mapped_landmarks: np.ndarray
    true_landmarks: np.ndarray
    status: np.ndarray
    slot_mode: bool
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    movers: int = 0
    body_radius: float = 0.25
    touching: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    lidar: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def _readonly(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=float)   # a copy: later steps never change a snapshot
    out.flags.writeable = False
    return out


def polygon_slots(points: np.ndarray, center: np.ndarray, side: float, phase: float
                  ) -> np.ndarray:
    """Each follower's vertex of the regular polygon of orientation ``phase`` (N, 2) [m].

    With ``phase`` the fitted ``phi*`` of :func:`fleet_env.formation.formation_errors` this is
    SPEC §7.3's rotation-invariant fit: followers in angular order k = 0..n-1 about ``center``
    get the vertices ``center + r e^{i(phi* + 2 pi k/n)}``.
    """
    slots = np.empty((points.shape[0], 2))
    slots[angular_order(points, center)] = center + polygon_offsets(points.shape[0], side,
                                                                    float(phase))
    return slots


def snapshot_of(sim, env_index: int = 0) -> SceneSnapshot:
    """The scene of sub-environment ``env_index`` of a :class:`~fleet_env.sim.FleetSimulator`."""
    if not isinstance(env_index, int) or not 0 <= env_index < sim.num_envs:
        raise ValueError(f"env_index must be an int in [0, {sim.num_envs}), got {env_index!r}")
    cfg = sim.config
    k = int(sim.step_index[env_index])
    row = int(sim.estimate_index[env_index])
    bank = sim.estimate_bank
    estimate = sim.estimates[row]
    track = sim.track_of(env_index)
    followers = np.array(sim.follower_states[env_index], dtype=float)
    center = bank["position"][row, k]
    status = np.array(sim.status[env_index])
    live = status == LIVE
    slot_mode, radius = bool(sim.state.formation[env_index, 0] > 0), sim.radius
    if cfg.fleet_management:
        radius = float(sim.state.formation[env_index, 1])
    slots = followers[:, :2].copy()
    radius_error = shape_error = np.zeros(1)
    if live.any():
        radius_error, _, shape_error, phase = formation_errors(
            followers[live, :2], center, radius, cfg.formation_side)
        slots[live] = (_slot_targets(sim, env_index, row, k)[live] if slot_mode else
                       polygon_slots(followers[live, :2], center, cfg.formation_side, phase))
        if slot_mode:       # the error to the assigned slots
            shape_error = np.linalg.norm(followers[live, :2] - slots[live], axis=-1)
    lo, hi = track.position.min(axis=0), track.position.max(axis=0)
    n_mapped = int(bank["map_size"][row, k])
    return SceneSnapshot(
        time=float(k * cfg.control_dt),
        step=k,
        leader_pose=_readonly([*track.position[k], track.heading[k]]),
        estimate_pose=_readonly([*center, bank["heading"][row, k]]),
        estimate_covariance=_readonly(bank["pose_covariance"][row, k, :2, :2]),
        leader_path=_readonly(track.position[:k + 1]),
        estimate_path=_readonly(bank["position"][row, :k + 1]),
        route=_readonly(track.position),
        track_bounds=(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])),
        followers=_readonly(followers),
        slots=_readonly(slots),
        radius=float(radius),
        side=float(cfg.formation_side),
        sensing_range=float(cfg.sensing_range),
        offset=float(cfg.robot.offset),
        half_axle=float(cfg.robot.half_axle),
        wheelbase=float(track.params.wheelbase),
        radius_error_rms=float(np.sqrt(np.mean(radius_error**2))),
        shape_error_rms=float(np.sqrt(np.mean(shape_error**2))),
        estimate_error=float(bank["position_error"][row, k]),
        mapped_landmarks=_readonly(estimate.map_landmarks[:n_mapped]),
        true_landmarks=_readonly(estimate.true_landmarks),
        status=_readonly(status),
        slot_mode=slot_mode,
        **_world_of(sim, env_index, followers, status),
    )


def _world_of(sim, env_index: int, followers: np.ndarray, status: np.ndarray) -> dict:
    """The snapshot's obstacle fields of env ``env_index``: its real discs, the followers
    touching one and, with the lidar, each follower's ranges."""
    cfg = sim.config
    world = cfg.world
    discs = np.asarray(sim.world.discs[env_index])
    real = discs[:, 2] > 0.0
    body = cfg.body_radius
    touching = (clearances(followers[:, :2], discs[real], body) < 0.0).any(axis=-1)
    lidar = np.zeros((len(followers), 0))
    if world.follower_sensor == "lidar":
        present = status != ABSENT
        visible = present[:, None] & present[None, :]
        lidar = lidar_ranges(followers[:, :2], followers[:, 2], world.lidar_beams, discs,
                             world.lidar_range, robots=True, robot_radius=body, visible=visible)
    return dict(obstacles=_readonly(discs[real]),
                movers=int(real[sim.world.static:].sum()), body_radius=float(body),
                touching=np.array(touching & (status != ABSENT)),
                lidar=_readonly(lidar))


def _slot_targets(sim, env_index: int, row: int, step: int) -> np.ndarray:
    """World positions ``x_c_hat + R(theta_hat) s_i`` of env ``env_index``'s assigned slots
    (N, 2) [m], about the leader estimate at ``step``."""
    return sim.estimate_bank["position"][row, step] + rotate_by(
        sim.state.slot_offsets[env_index], sim.estimate_bank["heading_cs"][row, step])
