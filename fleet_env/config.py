"""Typed, validated configuration of a fleet environment.

Every field of :class:`FleetConfig` is also a keyword argument of ``fleet_env.parallel_env``,
``fleet_env.env`` and ``gym.make("fleet_env/LeaderFollower-v0", ...)``. Invalid values raise
``ValueError`` naming the field; unknown keyword arguments raise ``TypeError``.

Defaults follow SPEC §7.2 (robot, formation, timing) and §1.4 (the "unknown dynamics" plant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

SCENARIOS = ("thesis_s1", "thesis_s2", "static", "victoria_park")
DYNAMICS = ("known", "unknown")
LOCALIZATIONS = ("ekf_slam", "truth")
ASSOCIATIONS = ("nearest", "known")


def _require(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ValueError(f"invalid config field {name!r}: {message}")


def _finite_positive(value: float, name: str) -> None:
    _require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0, name,
             f"must be a finite number > 0, got {value!r}")


def _finite_nonnegative(value: float, name: str) -> None:
    _require(isinstance(value, (int, float)) and math.isfinite(value) and value >= 0, name,
             f"must be a finite number >= 0, got {value!r}")


def _check_range(value: Any, name: str, positive: bool = True) -> None:
    ok = (
        isinstance(value, tuple)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)
        and value[0] <= value[1]
        and (value[0] > 0 if positive else value[0] >= 0)
    )
    _require(ok, name, f"must be a tuple (low, high) of finite numbers with "
                       f"{'0 <' if positive else '0 <='} low <= high, got {value!r}")


def _check_pair(value: Any, name: str) -> None:
    ok = (isinstance(value, tuple) and len(value) == 2
          and all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in value))
    _require(ok, name, f"must be a tuple of two finite numbers >= 0, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class RobotParams:
    """Follower robot parameters, thesis Table 3.1 / SPEC §0 (CoM model of SPEC §1.3).

    Attributes
    ----------
    mass : m [kg]
    inertia : I, yaw inertia about the centre of mass [kg m^2]
    offset : d, distance from the wheel-axle midpoint forward to the CoM / reference point [m]
    wheel_radius : r_w [m]
    half_axle : R, half the distance between the driving wheels [m]
    torque_limit : |tau_k| bound per wheel [N m]
    """

    mass: float = 10.0
    inertia: float = 5.0
    offset: float = 0.8
    wheel_radius: float = 0.05
    half_axle: float = 0.5
    torque_limit: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite_positive(getattr(self, f.name), f"robot.{f.name}")


@dataclass(frozen=True, kw_only=True)
class UnknownPlant:
    """The "unknown dynamics" plant of SPEC §1.4 [BEYOND THESIS: forms and values].

    Friction ``F(nu) = F_v nu + F_c tanh(nu/eps)``, disturbance
    ``tau_d(t) = scale * [0.5 sin(0.5 t), 0.2 sin(0.7 t + 1)] + white noise`` and a true
    mass/inertia differing from the nominal Table 3.1 values.
    """

    mass: float = 12.0
    inertia: float = 6.0
    viscous: tuple[float, float] = (1.0, 0.5)       # F_v [N s/m, N m s/rad]
    coulomb: tuple[float, float] = (2.0, 0.5)       # F_c [N, N m]
    coulomb_smoothing: float = 0.01                 # eps [m/s, rad/s]
    disturbance_amplitude: tuple[float, float] = (0.5, 0.2)   # [N, N m]
    disturbance_noise_std: tuple[float, float] = (0.1, 0.05)  # white noise, ZOH per substep

    def __post_init__(self) -> None:
        _finite_positive(self.mass, "plant.mass")
        _finite_positive(self.inertia, "plant.inertia")
        _finite_positive(self.coulomb_smoothing, "plant.coulomb_smoothing")
        for name in ("viscous", "coulomb", "disturbance_amplitude", "disturbance_noise_std"):
            _check_pair(getattr(self, name), f"plant.{name}")


@dataclass(frozen=True, kw_only=True)
class SlamSettings:
    """The leader's EKF-SLAM navigation unit in the env, SPEC §5.6 (small-scale leader).

    Attributes
    ----------
    association : ``"nearest"`` (nearest neighbour with chi^2 gates, SPEC §5.4) or ``"known"``.
    pool_size : number of distinct SLAM realisations per track; an episode uses realisation
        ``k`` drawn from its generator, each computed once (seeded by ``(seed, k)``) and
        shared by every env with the same track. ``None``: a fresh SLAM run per episode from
        the episode's generator (exact Monte Carlo, ~0.2-0.4 s per reset).
    seed : seed of the pooled realisations (landmark world, odometry and laser noise).
    landmark_density : landmarks per m^2 over the path's bounding box grown by
        ``landmark_margin`` (SPEC §5.6: 40 landmarks in 14 m x 8 m) [1/m^2].
    landmark_margin : [m]; landmark_spacing : minimum distance between landmarks [m].
    laser_range [m], laser_half_fov [rad], sigma_range [m], sigma_bearing [rad],
    detection_probability, clutter_rate (false detections per scan), laser_period [s].
    sigma_speed [m/s], sigma_steer [rad] : odometry noise (20 Hz = every env step).
    velocity_filter_time : first-order low-pass time constant of the leader velocity and
        acceleration estimates taken from odometry (SPEC §5.6) [s].
    """

    association: str = "nearest"
    pool_size: int | None = 16
    seed: int = 0
    landmark_density: float = 40.0 / 112.0
    landmark_margin: float = 3.0
    landmark_spacing: float = 1.0
    laser_range: float = 4.0
    laser_half_fov: float = math.pi / 2
    sigma_range: float = 0.05
    sigma_bearing: float = math.radians(1.0)
    detection_probability: float = 1.0
    clutter_rate: float = 0.0
    laser_period: float = 0.2
    sigma_speed: float = 0.02
    sigma_steer: float = math.radians(2.0)
    velocity_filter_time: float = 0.5

    def __post_init__(self) -> None:
        _require(self.association in ASSOCIATIONS, "slam.association",
                 f"must be one of {ASSOCIATIONS}, got {self.association!r}")
        _require(self.pool_size is None or (isinstance(self.pool_size, int)
                                            and not isinstance(self.pool_size, bool)
                                            and self.pool_size >= 1),
                 "slam.pool_size", f"must be None or an int >= 1, got {self.pool_size!r}")
        _require(isinstance(self.seed, int) and not isinstance(self.seed, bool)
                 and self.seed >= 0, "slam.seed", f"must be an int >= 0, got {self.seed!r}")
        for name in ("landmark_density", "laser_range", "laser_half_fov", "sigma_range",
                     "sigma_bearing", "laser_period", "velocity_filter_time"):
            _finite_positive(getattr(self, name), f"slam.{name}")
        for name in ("landmark_margin", "landmark_spacing", "clutter_rate", "sigma_speed",
                     "sigma_steer"):
            _finite_nonnegative(getattr(self, name), f"slam.{name}")
        _require(0.0 < self.detection_probability <= 1.0, "slam.detection_probability",
                 f"must be in (0, 1], got {self.detection_probability!r}")
        _require(self.laser_half_fov <= math.pi, "slam.laser_half_fov",
                 f"must be <= pi, got {self.laser_half_fov!r}")


@dataclass(frozen=True, kw_only=True)
class FleetConfig:
    """Configuration of the leader-follower fleet task.

    Attributes
    ----------
    n_followers : number of follower agents ``follower_0 ... follower_{n-1}`` (n >= 2).
    scenario : leader path: ``"thesis_s1"`` (Fig. 4.5), ``"thesis_s2"`` (Figs. 4.6-4.8),
        ``"static"`` (leader parked at the origin for ``static_duration`` seconds), or
        ``"victoria_park"`` (a window of the real Victoria Park EKF-SLAM trajectory, scaled).
    dynamics : ``"known"`` (Table 3.1, no friction/disturbance) or ``"unknown"`` (SPEC §1.4).
    localization : how followers see the leader: ``"ekf_slam"`` (the leader's EKF-SLAM
        estimate, SPEC §5; settings in ``slam``) or ``"truth"``.
    formation_side : polygon side L [m]; circumradius r = L / (2 sin(pi/n)).
    sensing_range : S_r, neighbours farther than this are masked out [m]; must be >= L.
    n_neighbors : k nearest neighbours in each observation (padded and masked).
    physics_dt : RK4 integration step [s].
    control_substeps : physics steps per env step (torques held, zero-order hold). The
        default 5 gives a 20 Hz control rate, at which the reference controllers of SPEC §7.4
        keep their accuracy (the thesis controllers are continuous-time laws).
    leader_speed : cruise speed V_c [m/s]; hold_time, ramp_time, tail_time: SPEC §7.1 timing [s].
    static_duration : episode length of the ``"static"`` scenario [s].
    victoria_park_window : the part (t0, t1) [s] of the 1,550 s Victoria Park run used as the
        leader path; victoria_park_scale : its scale factor (0.2: the truck's ~4.5 m minimum
        turning radius becomes ~0.9 m, about the small leader's 0.86 m).
    start_radius : rho_0, followers start on a ring of this radius (SPEC §7.1) [m].
    start_jitter : uniform position perturbation of each start, radius [m].
    start_heading_jitter : uniform heading perturbation, +/- [rad].
    center_gain, agent_gain : K_c [N/m], K_a [N/m] of the reward's formation potential U.
    potential_weight : weight of the potential term in the reward.
    effort_weight : weight of the ||tau||^2 control-effort term [1/(N m)^2].
    collision_distance : a follower closer than this to another follower or to the leader
        is in collision [m] (SPEC §7.3 d_safe).
    collision_penalty : reward penalty per collision per step.
    terminate_on_collision : end the episode for all agents at the first collision.
    runaway_speed : a follower whose |v| [m/s] or |omega| [rad/s] exceeds this has run out of
        control (the SPEC model has no speed limit: saturated torques accelerate a robot
        without bound until RK4 at 0.01 s diverges); the episode then terminates for all
        agents. Full torque needs > 1 s to get there, during which the formation potential
        grows fast, so ending an episode this way does not pay.
    max_cycles : optional cap on the episode length in env steps (else the scenario's end).
    observation_position_limit : observed positions are clipped to +/- this [m].
    observation_rate_limit : observed velocities, yaw rates and accelerations are clipped to
        +/- this [m/s, rad/s, m/s^2]. Both only matter for robots that ran far away or spin;
        they keep observations inside finite Box bounds.
    randomize_dynamics : with ``dynamics="unknown"``, draw each robot's true mass, inertia,
        friction and disturbance scale per episode from the ranges below (seeded).
    robot : nominal robot parameters (Table 3.1); ``plant`` : the unknown-dynamics plant;
        ``slam`` : the leader's EKF-SLAM settings (:class:`SlamSettings`).
    """

    n_followers: int = 3
    scenario: str = "thesis_s2"
    dynamics: str = "known"
    localization: str = "ekf_slam"
    formation_side: float = 1.5
    sensing_range: float = 3.0
    n_neighbors: int = 4
    physics_dt: float = 0.01
    control_substeps: int = 5
    leader_speed: float = 0.1
    hold_time: float = 30.0
    ramp_time: float = 5.0
    tail_time: float = 20.0
    static_duration: float = 60.0
    victoria_park_window: tuple[float, float] = (0.0, 90.0)
    victoria_park_scale: float = 0.2
    start_radius: float = 0.5
    start_jitter: float = 0.05
    start_heading_jitter: float = 0.2
    center_gain: float = 10.0
    agent_gain: float = 30.0
    potential_weight: float = 1.0
    effort_weight: float = 0.01
    collision_distance: float = 0.5
    collision_penalty: float = 1.0
    terminate_on_collision: bool = False
    runaway_speed: float = 25.0
    max_cycles: int | None = None
    observation_position_limit: float = 100.0
    observation_rate_limit: float = 20.0
    randomize_dynamics: bool = False
    mass_range: tuple[float, float] = (10.0, 14.0)
    inertia_range: tuple[float, float] = (5.0, 7.0)
    friction_scale_range: tuple[float, float] = (0.5, 1.5)
    disturbance_scale_range: tuple[float, float] = (0.5, 1.5)
    robot: RobotParams = field(default_factory=RobotParams)
    plant: UnknownPlant = field(default_factory=UnknownPlant)
    slam: SlamSettings = field(default_factory=SlamSettings)

    def __post_init__(self) -> None:
        _require(isinstance(self.n_followers, int) and not isinstance(self.n_followers, bool)
                 and self.n_followers >= 2, "n_followers",
                 f"must be an int >= 2, got {self.n_followers!r}")
        _require(self.scenario in SCENARIOS, "scenario",
                 f"must be one of {SCENARIOS}, got {self.scenario!r}")
        _require(self.dynamics in DYNAMICS, "dynamics",
                 f"must be one of {DYNAMICS}, got {self.dynamics!r}")
        _require(self.localization in LOCALIZATIONS, "localization",
                 f"must be one of {LOCALIZATIONS}, got {self.localization!r}")
        for name in ("formation_side", "sensing_range", "physics_dt", "leader_speed",
                     "ramp_time", "static_duration", "start_radius", "center_gain", "victoria_park_scale",
                     "collision_distance", "observation_position_limit", "runaway_speed",
                     "observation_rate_limit"):
            _finite_positive(getattr(self, name), name)
        for name in ("hold_time", "tail_time", "start_jitter", "start_heading_jitter",
                     "agent_gain", "potential_weight", "effort_weight", "collision_penalty"):
            _finite_nonnegative(getattr(self, name), name)
        _require(self.sensing_range >= self.formation_side, "sensing_range",
                 f"must be >= formation_side ({self.formation_side}) so that every repelling "
                 f"neighbour is sensed (SPEC §3.1), got {self.sensing_range}")
        _require(isinstance(self.n_neighbors, int) and not isinstance(self.n_neighbors, bool)
                 and self.n_neighbors >= 1, "n_neighbors",
                 f"must be an int >= 1, got {self.n_neighbors!r}")
        _require(isinstance(self.control_substeps, int)
                 and not isinstance(self.control_substeps, bool)
                 and self.control_substeps >= 1, "control_substeps",
                 f"must be an int >= 1, got {self.control_substeps!r}")
        _require(self.max_cycles is None or (isinstance(self.max_cycles, int)
                                             and not isinstance(self.max_cycles, bool)
                                             and self.max_cycles >= 1),
                 "max_cycles", f"must be None or an int >= 1, got {self.max_cycles!r}")
        for name in ("terminate_on_collision", "randomize_dynamics"):
            _require(isinstance(getattr(self, name), bool), name,
                     f"must be a bool, got {getattr(self, name)!r}")
        for name in ("mass_range", "inertia_range"):
            _check_range(getattr(self, name), name, positive=True)
        for name in ("friction_scale_range", "disturbance_scale_range"):
            _check_range(getattr(self, name), name, positive=False)
        _require(isinstance(self.robot, RobotParams), "robot",
                 f"must be a RobotParams, got {type(self.robot).__name__}")
        _check_range(self.victoria_park_window, "victoria_park_window", positive=False)
        _require(isinstance(self.slam, SlamSettings), "slam",
                 f"must be a SlamSettings, got {type(self.slam).__name__}")
        _require(isinstance(self.plant, UnknownPlant), "plant",
                 f"must be an UnknownPlant, got {type(self.plant).__name__}")
        spacing = 2.0 * self.start_radius * math.sin(math.pi / self.n_followers)
        _require(2.0 * self.start_jitter < 0.8 * spacing, "start_jitter",
                 f"{self.start_jitter} m could make starts coincide: the start ring spacing is "
                 f"{spacing:.3f} m; use start_jitter < {0.4 * spacing:.3f} or a larger "
                 f"start_radius")

    @property
    def circumradius(self) -> float:
        """r = L / (2 sin(pi/n)), thesis (4.12) / SPEC §3.4 [m]."""
        return self.formation_side / (2.0 * math.sin(math.pi / self.n_followers))

    @property
    def control_dt(self) -> float:
        """Duration of one env step [s]."""
        return self.physics_dt * self.control_substeps

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(f"follower_{i}" for i in range(self.n_followers))


def make_config(config: FleetConfig | None = None, **overrides: Any) -> FleetConfig:
    """Build a :class:`FleetConfig` from keyword arguments (``TypeError`` on unknown keys)."""
    names = {f.name for f in fields(FleetConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TypeError(f"unknown config field(s) {unknown}; valid fields: {sorted(names)}")
    # Lists (e.g. from JSON or a command line) are accepted where tuples are expected.
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    if config is None:
        return FleetConfig(**overrides)
    if not isinstance(config, FleetConfig):
        raise TypeError(f"config must be a FleetConfig, got {type(config).__name__}")
    return replace(config, **overrides)
