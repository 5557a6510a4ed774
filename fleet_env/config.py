"""Typed, validated configuration of a fleet environment.

Every field of :class:`FleetConfig` is also a keyword argument of ``fleet_env.parallel_env``,
``fleet_env.env`` and ``gym.make("fleet_env/LeaderFollower-v0", ...)``. Invalid values raise
``ValueError`` naming the field (a value of the wrong type, e.g. ``True`` for a number, raises
:class:`fleet_env.validation.FieldTypeError`, both a ``ValueError`` and a ``TypeError``);
unknown keyword arguments raise ``TypeError``. Python and numpy scalars are accepted alike
(``np.int64(3)``, ``np.float32(1.5)``) and stored as Python ``int``/``float``; the checks are
those of :mod:`fleet_env.validation`.

Defaults follow SPEC §7.2 (robot, formation, timing) and §1.4 (the "unknown dynamics" plant).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any

from fleet_env.fleet import FleetManagement
from fleet_env.formation import PotentialGains
from fleet_env.paths import RandomPaths, check_leader_path
from fleet_env.presets import task_overrides
from fleet_env.slam.association import AssociationConfig
from fleet_env.slam.laser import LaserConfig
from fleet_env.slam.simulate import OdometryNoise
from fleet_env.slam.tentative import MoverRejection
from fleet_env.validation import (
    check_choice,
    check_count,
    check_flag,
    check_instance,
    check_interval,
    check_pair,
    check_positive,
    fail,
)
from fleet_env.world import ObstacleWorld

SCENARIOS = ("thesis_s1", "thesis_s2", "static", "victoria_park", "random", "custom")
DYNAMICS = ("known", "unknown")
LOCALIZATIONS = ("ekf_slam", "truth")
NAVIGATIONS = ("truth", "estimate")
ASSOCIATIONS = ("nearest", "known")
#: What a policy's action means (docs/action_modes.md, :mod:`fleet_env.actions`).
ACTION_MODES = ("torque", "velocity", "residual")
#: The reference controllers by name (:mod:`fleet_env.control.policies`), e.g. the reference
#: law of ``action_mode="residual"``.
REFERENCE_POLICIES = ("pf_fbl", "pf_fbl_ff", "nn_adaptive", "nn_pd")
#: ``leader_mode`` values: the scripted track, the reactive leader (docs/reactive_leader.md)
#: and the ``"leader"`` agent of the PettingZoo views (docs/leader.md, "The leader as an agent").
LEADER_MODES = ("scripted", "reactive", "agent")
#: The leader's agent name with ``leader_mode="agent"`` (last in ``possible_agents``).
LEADER_AGENT = "leader"

#: Largest episode a config may describe, in env steps (the leader's track is built in full
#: at the first reset whatever ``max_cycles`` is): 100,000 steps are 5,000 s at the default
#: 20 Hz, 32 times the default S2 episode.
MAX_EPISODE_STEPS = 100_000
#: Largest ``control_substeps`` (physics steps per env step).
MAX_CONTROL_SUBSTEPS = 1_000
#: Largest number of physics (RK4) steps of an episode's track, ``steps * control_substeps``:
#: the leader's track is integrated once per track at every one of them (about 15 s at the
#: limit); the default S2 episode has 15,720.
MAX_EPISODE_PHYSICS_STEPS = 1_000_000
#: Largest ``runaway_speed`` [m/s, rad/s]: the runaway check must fire while the state is still
#: far from float64 overflow (kinetic terms square the speeds).
MAX_RUNAWAY_SPEED = 1e6
#: Default observation position limit [m] of small formations (and its floor for large ones).
OBSERVATION_POSITION_FLOOR = 100.0
#: Margin of the derived observation position limit over the formation's extent.
OBSERVATION_POSITION_MARGIN = 2.0


def _set(config: Any, name: str, value: Any) -> None:
    """Store a field's canonical value (Python scalars, tuples) in a frozen dataclass."""
    object.__setattr__(config, name, value)


def _check_fields(config: Any, prefix: str, check: Callable[..., Any], names: tuple[str, ...],
                  **options: Any) -> None:
    """Apply one :mod:`fleet_env.validation` check to several fields, storing the result."""
    for name in names:
        _set(config, name, check(f"{prefix}{name}", getattr(config, name), **options))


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
        _check_fields(self, "robot.", check_positive, tuple(f.name for f in fields(self)))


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
        _check_fields(self, "plant.", check_positive, ("mass", "inertia", "coulomb_smoothing"))
        _check_fields(self, "plant.", check_pair,
                      ("viscous", "coulomb", "disturbance_amplitude", "disturbance_noise_std"))


@dataclass(frozen=True, kw_only=True)
class SlamSettings:
    """The leader's EKF-SLAM navigation unit in the env, SPEC §5.6 (small-scale leader).

    The sensor, odometry and association models are the SLAM package's own configuration
    types, with their defaults (the SPEC §5.6 small leader); this class adds what the env
    decides: the landmark world, the scan schedule, pooling and the velocity filter.

    Attributes
    ----------
    association : ``"nearest"`` (nearest neighbour with chi^2 gates, SPEC §5.4) or ``"known"``.
    gates : the nearest-neighbour gates and tentative-landmark rule
        (:class:`fleet_env.slam.AssociationConfig`).
    laser : the range-bearing laser (:class:`fleet_env.slam.LaserConfig`: ``max_range`` 4 m,
        ``half_fov`` pi/2, ``sigma_range`` 0.05 m, ``sigma_bearing`` 1 deg,
        ``detection_prob`` 1, ``clutter_rate`` 0 per scan).
    odometry : odometry noise, ``sigma_speed`` 0.02 m/s and ``sigma_steer`` 2 deg per env
        step (20 Hz) (:class:`fleet_env.slam.OdometryNoise`).
    laser_period : time between laser scans [s], rounded to a whole number of env steps.
    pool_size : number of distinct SLAM realisations per track; an episode uses realisation
        ``k`` drawn from its generator, each computed once (seeded by ``(seed, k)``) and
        shared by every env with the same track. ``None``: a fresh SLAM run per episode from
        the episode's generator (exact Monte Carlo, ~0.2-0.4 s per reset). Not used by an
        agent leader (``leader_mode="agent"``), whose SLAM runs online in every episode.
    seed : seed of the pooled realisations (landmark world, odometry and laser noise).
    landmark_density : landmarks per m^2 over the path's bounding box grown by
        ``landmark_margin`` (SPEC §5.6: 40 landmarks in 14 m x 8 m) [1/m^2].
    landmark_margin : [m]; landmark_spacing : minimum distance between landmarks [m].
    velocity_filter_time : first-order low-pass time constant of the leader velocity and
        acceleration estimates taken from odometry (SPEC §5.6) [s].
    moving_landmarks : number of moving point objects the laser also sees (issue 13, thesis
        future work 3; docs/slam_moving.md): each goes straight at ``mover_speed`` and bounces
        inside the landmark world's bounding box, drawn per realisation from a child of its
        generator (so the static world, odometry and laser draws stay those of a static
        world). 0 (default): today's static world, bit for bit. Needs ``association="nearest"``
        (known association would hand the filter the movers' labels).
    mover_speed : speed of every moving object [m/s] (0.3).
    mover_rejection : the leader filter's track-and-reject rule for new features
        (:class:`fleet_env.slam.tentative.MoverRejection`), used when ``moving_landmarks > 0``;
        ``None``: plain nearest-neighbour mapping, which maps the movers.

    Example: ``SlamSettings(laser=LaserConfig(sigma_range=0.1), pool_size=None)``,
    ``SlamSettings(moving_landmarks=5)``.
    """

    association: str = "nearest"
    gates: AssociationConfig = field(default_factory=AssociationConfig)
    laser: LaserConfig = field(default_factory=LaserConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    laser_period: float = 0.2
    pool_size: int | None = 16
    seed: int = 0
    landmark_density: float = 40.0 / 112.0
    landmark_margin: float = 3.0
    landmark_spacing: float = 1.0
    velocity_filter_time: float = 0.5
    moving_landmarks: int = 0
    mover_speed: float = 0.3
    mover_rejection: MoverRejection | None = field(default_factory=MoverRejection)

    def __post_init__(self) -> None:
        check_choice("slam.association", self.association, ASSOCIATIONS)
        check_instance("slam.gates", self.gates, AssociationConfig)
        check_instance("slam.laser", self.laser, LaserConfig)
        check_instance("slam.odometry", self.odometry, OdometryNoise)
        if self.pool_size is not None:
            _set(self, "pool_size", check_count("slam.pool_size", self.pool_size, 1))
        _set(self, "seed", check_count("slam.seed", self.seed))
        _check_fields(self, "slam.", check_positive,
                      ("laser_period", "landmark_density", "velocity_filter_time"))
        _check_fields(self, "slam.", check_positive, ("landmark_margin", "landmark_spacing"),
                      allow_zero=True)
        _set(self, "moving_landmarks", check_count("slam.moving_landmarks", self.moving_landmarks))
        _set(self, "mover_speed", check_positive("slam.mover_speed", self.mover_speed))
        if self.mover_rejection is not None:
            check_instance("slam.mover_rejection", self.mover_rejection, MoverRejection)
        if self.moving_landmarks and self.association != "nearest":
            fail("slam.moving_landmarks", "needs slam.association='nearest' (known association "
                 "would give the filter the movers' labels)", self.moving_landmarks)

    @property
    def filter_rejection(self) -> MoverRejection | None:
        """The rule the leader's filter runs: ``mover_rejection`` with movers, else none
        (a static world keeps today's filter)."""
        return self.mover_rejection if self.moving_landmarks else None


@dataclass(frozen=True, kw_only=True)
class FleetConfig:
    """Configuration of the leader-follower fleet task.

    Attributes
    ----------
    n_followers : number of follower agents ``follower_0 ... follower_{n-1}`` (n >= 2).
    scenario : leader path: ``"thesis_s1"`` (Fig. 4.5), ``"thesis_s2"`` (Figs. 4.6-4.8),
        ``"static"`` (leader parked at the origin for ``static_duration`` seconds), or
        ``"victoria_park"`` (a window of the real Victoria Park EKF-SLAM trajectory, scaled),
        ``"random"`` (a fresh smooth random path every episode, drawn from the reset's
        generator: ``random_path``, docs/leader.md) or ``"custom"`` (``leader_path``).
    leader_path : the ``"custom"`` scenario's waypoints, an (m, 2) array [m] (stored as a
        tuple of pairs; required with ``"custom"`` and refused otherwise): finite, at least 4,
        no two consecutive equal, and a spline the car can follow (curvature at most
        tan(35 deg) / 0.6 m = 1.17 1/m), else ``ValueError`` naming ``leader_path``.
    leader_path_smoothing : the ``splprep`` smoothing factor s of ``leader_path``'s spline
        (0: interpolating; S2 uses 0.1) [m^2].
    random_path : the distribution of ``"random"`` paths (:class:`fleet_env.paths.RandomPaths`:
        arc length 10 m, waypoints 1 m apart turning up to 40 deg, curvature below 60 % of
        the car's 1.17 1/m). Random paths need a fresh leader SLAM run per episode:
        ``slam.pool_size`` is not used with them.
    leader_navigation : what the leader's path-tracking steering uses: ``"truth"`` (its true
        pose; the track is then fixed by the path) or ``"estimate"`` (its own EKF-SLAM
        estimate of the axle pose, held over each control period, so estimate errors move
        the real leader off the path as on a real robot; needs ``localization="ekf_slam"``).
        With ``"estimate"`` a SLAM realisation is a (true track, estimate) pair made in one
        closed loop (:func:`fleet_env.leader_slam.navigated_realisation`), pooled for a fixed
        path as ``slam.pool_size`` says.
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
    start_radius : rho_0, followers start on a ring of this radius (SPEC §7.1) [m], or on a
        larger one when neighbours would start closer than ``collision_distance +
        start_jitter``: the ring's radius is :attr:`start_ring_radius`
        ``= max(start_radius, (collision_distance + start_jitter) / (2 sin(pi/n)))`` (0.5 m
        for n = 3..5 with the defaults, 0.55 m at n = 6, 1.06 m at n = 12). A ring grown past
        ``start_radius`` has its centre moved away from the leader's start until the ring is
        ``collision_distance`` from it; a start the jitter puts in collision is redrawn, so
        no follower starts in collision (:func:`fleet_env.scenarios.start_poses`).
    start_jitter : uniform position perturbation of each start, radius [m].
    start_heading_jitter : uniform heading perturbation, +/- [rad].
    potential : K_c, K_a of the reward's formation potential U
        (:class:`~fleet_env.formation.PotentialGains`); ``center_gain`` and ``agent_gain``
        read them, and are accepted as flat keyword arguments by :func:`make_config` and
        every env constructor.
    potential_weight : weight of the potential term in the reward.
    effort_weight : weight of the ||tau||^2 control-effort term [1/(N m)^2].
    collision_distance : a follower closer than this to another follower or to the leader
        is in collision [m] (SPEC §7.3 d_safe). No follower starts in collision (see
        ``start_radius``). On S2 the start ring's centre is 1 m behind the leader, so the
        front follower starts ~0.5-0.59 m from it and is then pushed to ~0.29 m by its two
        neighbours' repulsion within 0.7 s: the ~20 collision steps the reference controllers
        log there are real approaches below d_safe (SPEC §7.4 finding 5, d_min FL ~ 0.3 m),
        not an artefact of the start.
    collision_penalty : reward penalty per collision per step.
    terminate_on_collision : end the episode for all agents at the first collision.
    runaway_speed : a follower whose |v| [m/s] or |omega| [rad/s] exceeds this has run out of
        control (the SPEC model has no speed limit: saturated torques accelerate a robot
        without bound until RK4 at 0.01 s diverges); the episode then terminates for all
        agents. Full torque needs > 1 s to get there, during which the formation potential
        grows fast, so ending an episode this way does not pay.
    max_cycles : optional cap on the episode length in env steps (else the scenario's end).
    action_mode : what an action is (docs/action_modes.md, :mod:`fleet_env.actions`):
        ``"torque"`` (default): ``[tau_right, tau_left]`` [N m] in ``+/- torque_limit``;
        ``"velocity"``: a body-velocity command ``(v, omega)`` normalised to [-1, 1] by
        ``velocity_limits``, tracked by the inner loop of feedback linearisation (4.5) on the
        *nominal* model, ``u = velocity_gain (nu_cmd - nu)``; ``"residual"``: an action in
        [-1, 1] times ``residual_scale`` added to the torque of the reference controller
        ``residual_policy``. Normalised actions outside [-1, 1] are clipped to it.
    velocity_limits : ``(v_max [m/s], omega_max [rad/s])`` of velocity commands (> 0); the
        defaults hold every reference controller's commands on the thesis task (C2's start
        transient asks up to 1.14 m/s).
    velocity_gain : K [1/s] of the velocity loop; ``0 < velocity_gain * control_dt <= 1``
        (1: the error of the nominal model is removed in one control period) with
        ``action_mode="velocity"``.
    residual_policy : the reference controller of ``action_mode="residual"`` (one of
        :data:`REFERENCE_POLICIES`, with its default gains; C2 by default).
    residual_scale : [N m] per unit residual action (> 0).

    Episode size: a config whose scenario episode exceeds :data:`MAX_EPISODE_STEPS` env steps
    or :data:`MAX_EPISODE_PHYSICS_STEPS` physics steps (e.g. ``leader_speed=1e-9``,
    ``physics_dt=1e-5``, ``victoria_park_window=(0, 1e9)``) is refused with the numbers, as are
    ``control_substeps > MAX_CONTROL_SUBSTEPS`` and ``runaway_speed > MAX_RUNAWAY_SPEED``.
    observation_position_limit : observed positions, r and L are clipped to +/- this [m].
        ``None`` (default): derived from the formation, ``max(100, 2 * extent)`` with
        ``extent = r + rho + max(1 m, rho + collision_distance)`` (rho the start ring's
        radius, whose centre is ~1 m from the leader), i.e. 100 m up to n ~ 120 at L = 1.5 m,
        829 m at n = 1000 (r = 238.7 m, rho = 87.5 m); see :attr:`formation_extent`. A set value below ``max(extent, L)`` would clip the
        formation itself and is refused naming both numbers.
    observation_rate_limit : observed velocities, yaw rates and accelerations are clipped to
        +/- this [m/s, rad/s, m/s^2]. Both only matter for robots that ran far away or spin;
        they keep observations inside finite Box bounds.
    randomize_dynamics : with ``dynamics="unknown"``, draw each robot's true mass, inertia,
        friction and disturbance scale per episode from the ranges below (seeded).
    robot : nominal robot parameters (Table 3.1); ``plant`` : the unknown-dynamics plant;
        ``slam`` : the leader's EKF-SLAM settings (:class:`SlamSettings`).
    fleet : fleet management (:class:`fleet_env.fleet.FleetManagement`; docs/
        fleet_management.md): the target ``formation`` (``"polygon"``, a slot shape or an
        (n, 2) slot array), ``slot_assignment``, ``formation_schedule``, ``failures``,
        ``arrivals``, ``failure_rate`` and the leader's broadcast (``broadcast_delay``,
        ``broadcast_dropout``, ``broadcast_period``, ``neighbor_noise``). Each of its fields is
        also a flat keyword (``parallel_env(formation="wedge")``). The default is the thesis
        task, unchanged.
    world : obstacles, contact and the followers' obstacle sensor
        (:class:`fleet_env.world.ObstacleWorld`; docs/obstacles.md): ``obstacles``,
        ``moving_obstacles``, ``follower_sensor``, ``lidar_beams``, ``lidar_range``, ... Each
        of its fields is also a flat keyword (``parallel_env(obstacles="forest")``). The
        default is an empty world, unchanged.
    leader_mode : ``"scripted"`` (default: the leader drives its track on time, whatever the
        followers do) or ``"reactive"`` (docs/reactive_leader.md: the same planned motion
        re-timed per env by a rate r in [0, 1] that falls when the formation error rises; the
        leader slows, stops and waits for its fleet, and resumes when it has recovered),
        or ``"agent"`` (docs/leader.md: ``"leader"`` is an agent of the PettingZoo views
        whose ``[speed, steering]`` commands drive the car, with its SLAM run online; the
        fixed-shape views refuse it; no fleet management, ``leader_navigation="truth"``).
    leader_max_speed : the agent leader's largest speed command [m/s] (default 0.2, twice
        the default cruise ``leader_speed``): action ``a_0`` in [-1, 1] is the speed
        ``(a_0 + 1) / 2 * leader_max_speed``.
    leader_progress_weight, leader_error_weight : the agent leader's reward per step
        ``leader_progress_weight * ds - leader_error_weight * mean formation_error`` [1/m]
        (defaults 1.0 and 0.02: a mean error of 0.25 m costs what cruising at 0.1 m/s gains).
    reactive_resume_error, reactive_stop_error : the reactive leader's thresholds [m] on the
        formation error (the largest ``formation_error`` of the live followers at the last
        evaluation: the SPEC §7.3 shape error, or the slot error in slot mode). At or below
        ``reactive_resume_error`` (default 0.25 m) the leader aims for full pace (r = 1); between
        the two the target falls linearly; at or above ``reactive_stop_error`` (default 0.5 m,
        > resume) it stops (r = 0) and stays stopped until the error is back at or below
        ``reactive_resume_error`` (hysteresis). The rate moves towards its target by at most
        ``control_dt / ramp_time`` per step: the leader slows down and starts again no harder
        than its own ramp (at most V_c / ramp_time = 0.02 m/s^2 with the defaults).
    reactive_time_limit : a reactive episode is truncated when the leader's clock reaches the
        track's end or after ``reactive_time_limit`` times the scripted episode's steps
        (default 2.0, >= 1), whichever comes first (and ``max_cycles``).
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
    leader_path: tuple[tuple[float, float], ...] | None = None
    leader_path_smoothing: float = 0.0
    random_path: RandomPaths = field(default_factory=RandomPaths)
    leader_navigation: str = "truth"
    start_radius: float = 0.5
    start_jitter: float = 0.05
    start_heading_jitter: float = 0.2
    potential: PotentialGains = field(default_factory=PotentialGains)
    potential_weight: float = 1.0
    effort_weight: float = 0.01
    collision_distance: float = 0.5
    collision_penalty: float = 1.0
    terminate_on_collision: bool = False
    runaway_speed: float = 25.0
    max_cycles: int | None = None
    action_mode: str = "torque"
    velocity_limits: tuple[float, float] = (1.5, 2.0)
    velocity_gain: float = 20.0
    residual_policy: str = "nn_adaptive"
    residual_scale: float = 1.0
    observation_position_limit: float | None = None
    observation_rate_limit: float = 20.0
    randomize_dynamics: bool = False
    mass_range: tuple[float, float] = (10.0, 14.0)
    inertia_range: tuple[float, float] = (5.0, 7.0)
    friction_scale_range: tuple[float, float] = (0.5, 1.5)
    disturbance_scale_range: tuple[float, float] = (0.5, 1.5)
    robot: RobotParams = field(default_factory=RobotParams)
    plant: UnknownPlant = field(default_factory=UnknownPlant)
    slam: SlamSettings = field(default_factory=SlamSettings)
    fleet: FleetManagement = field(default_factory=FleetManagement)
    world: ObstacleWorld = field(default_factory=ObstacleWorld)
    leader_mode: str = "scripted"
    reactive_resume_error: float = 0.25
    reactive_stop_error: float = 0.5
    reactive_time_limit: float = 2.0
    leader_max_speed: float = 0.2
    leader_progress_weight: float = 1.0
    leader_error_weight: float = 0.02

    def __post_init__(self) -> None:
        _set(self, "n_followers", check_count("n_followers", self.n_followers, 2))
        check_choice("scenario", self.scenario, SCENARIOS)
        check_choice("dynamics", self.dynamics, DYNAMICS)
        check_choice("localization", self.localization, LOCALIZATIONS)
        self._check_leader()
        _check_fields(self, "", check_positive,
                      ("formation_side", "sensing_range", "physics_dt", "leader_speed",
                       "ramp_time", "static_duration", "start_radius", "victoria_park_scale", "collision_distance",
                       "runaway_speed", "observation_rate_limit"))
        _check_fields(self, "", check_positive,
                      ("hold_time", "tail_time", "start_jitter", "start_heading_jitter",
                       "potential_weight", "effort_weight", "collision_penalty"),
                      allow_zero=True)
        if self.sensing_range < self.formation_side:
            fail("sensing_range", f"must be >= formation_side ({self.formation_side}) so that "
                 f"every repelling neighbour is sensed (SPEC §3.1)", self.sensing_range)
        _check_fields(self, "", check_count, ("n_neighbors", "control_substeps"), minimum=1)
        if self.control_substeps > MAX_CONTROL_SUBSTEPS:
            fail("control_substeps", f"must be <= MAX_CONTROL_SUBSTEPS = {MAX_CONTROL_SUBSTEPS}",
                 self.control_substeps)
        if self.runaway_speed > MAX_RUNAWAY_SPEED:
            fail("runaway_speed", f"must be <= MAX_RUNAWAY_SPEED = {MAX_RUNAWAY_SPEED:g} m/s "
                 f"(rad/s)", self.runaway_speed)
        if self.max_cycles is not None:
            _set(self, "max_cycles", check_count("max_cycles", self.max_cycles, 1))
        _check_fields(self, "", check_flag, ("terminate_on_collision", "randomize_dynamics"))
        _check_fields(self, "", check_interval, ("mass_range", "inertia_range"),
                      allow_zero=False)
        _check_fields(self, "", check_interval,
                      ("friction_scale_range", "disturbance_scale_range", "victoria_park_window"))
        check_instance("potential", self.potential, PotentialGains)
        check_instance("robot", self.robot, RobotParams)
        check_instance("slam", self.slam, SlamSettings)
        check_instance("plant", self.plant, UnknownPlant)
        check_instance("fleet", self.fleet, FleetManagement)
        check_instance("world", self.world, ObstacleWorld)
        spacing = 2.0 * self.start_ring_radius * math.sin(math.pi / self.n_followers)
        if not 2.0 * self.start_jitter < 0.8 * spacing:
            fail("start_jitter", f"could make starts coincide: the start ring spacing is "
                 f"{spacing:.3f} m; use start_jitter < {0.4 * spacing:.3f} or a larger "
                 f"start_radius", self.start_jitter)
        self._check_leader_mode()
        self._check_episode_size()
        self._set_position_limit()
        self._check_fleet()
        self._check_actions()

    def _check_actions(self) -> None:
        """The action-interface fields (docs/action_modes.md)."""
        check_choice("action_mode", self.action_mode, ACTION_MODES)
        check_choice("residual_policy", self.residual_policy, REFERENCE_POLICIES)
        _set(self, "velocity_limits",
             check_pair("velocity_limits", self.velocity_limits, allow_zero=False))
        _check_fields(self, "", check_positive, ("velocity_gain", "residual_scale"))
        step = self.velocity_gain * self.control_dt
        if self.action_mode == "velocity" and step > 1.0:
            fail("velocity_gain", f"must satisfy velocity_gain * control_dt <= 1 (the discrete "
                 f"velocity loop overshoots beyond; control_dt = {self.control_dt:g} s, so at "
                 f"most {1.0 / self.control_dt:g} 1/s)", self.velocity_gain)

    def _check_leader(self) -> None:
        """The leader's path and navigation fields (see the class docstring)."""
        from fleet_env.scenarios import LeaderParams  # scenarios imports config

        check_instance("random_path", self.random_path, RandomPaths)
        check_choice("leader_navigation", self.leader_navigation, NAVIGATIONS)
        if self.leader_navigation == "estimate" and self.localization != "ekf_slam":
            fail("leader_navigation", "'estimate' needs localization='ekf_slam' (the leader "
                 "steers on its SLAM estimate)", self.leader_navigation)
        _set(self, "leader_path_smoothing", check_positive(
            "leader_path_smoothing", self.leader_path_smoothing, allow_zero=True))
        if self.scenario != "custom":
            if self.leader_path is not None:
                fail("leader_path", f"is the 'custom' scenario's path; set scenario='custom' "
                     f"(scenario is {self.scenario!r})", "(m, 2) waypoints")
            return
        if self.leader_path is None:
            fail("leader_path", "is required with scenario='custom': an (m, 2) array of "
                 "waypoints [m]", None)
        points = check_leader_path(self.leader_path, self.leader_path_smoothing,
                                   LeaderParams().max_curvature)
        _set(self, "leader_path", tuple((float(x), float(y)) for x, y in points))

    def _check_leader_mode(self) -> None:
        """``leader_mode`` and the reactive leader's thresholds and time limit."""
        check_choice("leader_mode", self.leader_mode, LEADER_MODES)
        _set(self, "reactive_resume_error", check_positive(
            "reactive_resume_error", self.reactive_resume_error, allow_zero=True))
        _set(self, "reactive_stop_error", check_positive("reactive_stop_error",
                                                         self.reactive_stop_error))
        if not self.reactive_stop_error > self.reactive_resume_error:
            fail("reactive_stop_error", f"must be > reactive_resume_error "
                 f"({self.reactive_resume_error}): the leader resumes below the error at which "
                 f"it stops (hysteresis)", self.reactive_stop_error)
        _set(self, "reactive_time_limit", check_positive("reactive_time_limit",
                                                         self.reactive_time_limit))
        if not self.reactive_time_limit >= 1.0:
            fail("reactive_time_limit", "must be >= 1 (a factor of the scripted episode's "
                 "duration)", self.reactive_time_limit)
        if self.reactive and not self.fleet.perfect_link:
            fail("leader_mode", "'reactive' needs a perfect leader broadcast (no "
                 "broadcast_delay, broadcast_dropout or broadcast_period): the held messages "
                 "of a re-timed leader are not implemented", self.leader_mode)
        self._check_agent_leader()

    def _check_agent_leader(self) -> None:
        """The agent leader's speed bound and reward weights, and what it cannot combine with."""
        _set(self, "leader_max_speed", check_positive("leader_max_speed",
                                                      self.leader_max_speed))
        _check_fields(self, "", check_positive, ("leader_progress_weight",
                                                 "leader_error_weight"), allow_zero=True)
        if self.leader_mode != "agent":
            return
        if self.leader_navigation != "truth":
            fail("leader_mode", "'agent' steers by its own commands: leader_navigation must "
                 "stay 'truth' (the path-tracking steering it selects is not used)",
                 self.leader_mode)
        if not self.fleet.is_default:
            fail("leader_mode", "'agent' does not support fleet management (formation, "
                 "failures, arrivals, broadcast settings): use the default fleet",
                 self.leader_mode)
        for name in ("reactive_resume_error", "reactive_stop_error", "reactive_time_limit"):
            if getattr(self, name) != FleetConfig.__dataclass_fields__[name].default:
                fail(name, "is a setting of leader_mode='reactive'; the agent leader's pace "
                     "is its own speed command", getattr(self, name))

    def _check_fleet(self) -> None:
        """Fleet management's fields against this fleet and episode (times inside the
        episode, follower indices, slot arrays of n rows)."""
        from fleet_env.scenarios import (  # scenarios imports config
            TrackSpec,
            episode_duration,
        )

        if self.fleet.is_default:
            return
        self.fleet.check_against(self.n_followers, episode_duration(TrackSpec.of(self)),
                                 self.control_dt, self.collision_distance)

    def _set_position_limit(self) -> None:
        """Derive ``observation_position_limit`` if unset, else refuse one that clips the
        formation (SPEC §3.4: the followers settle at r from the leader)."""
        if self.observation_position_limit is None:
            _set(self, "observation_position_limit", self.derived_position_limit)
            return
        _set(self, "observation_position_limit",
             check_positive("observation_position_limit", self.observation_position_limit))
        needed = max(self.formation_extent, self.formation_side)
        if self.observation_position_limit < needed:
            fail("observation_position_limit", f"would clip the formation's observations: "
                 f"followers settle at r = {self.circumradius:.4g} m from the leader and start "
                 f"up to r + rho + max(1 m, rho + collision_distance) = {needed:.4g} m away "
                 f"(rho = {self.start_ring_radius:.4g} m, the start ring); use at least "
                 f"{needed:.4g} m or leave it None (derived: {self.derived_position_limit:.4g} m)",
                 self.observation_position_limit)

    def _check_episode_size(self) -> None:
        """Refuse an episode longer than :data:`MAX_EPISODE_STEPS` env steps or
        :data:`MAX_EPISODE_PHYSICS_STEPS` physics steps, before anything is allocated."""
        from fleet_env.scenarios import (  # scenarios imports config
            TrackSpec,
            episode_duration,
            episode_steps,
        )

        spec = TrackSpec.of(self)
        steps = episode_steps(spec)
        physics = steps * self.control_substeps
        if self.reactive and steps * self.reactive_time_limit > MAX_EPISODE_STEPS:
            fail("reactive_time_limit", f"makes the reactive episode {steps:.4g} x "
                 f"{self.reactive_time_limit:g} env steps, more than MAX_EPISODE_STEPS = "
                 f"{MAX_EPISODE_STEPS}", self.reactive_time_limit)
        if steps <= MAX_EPISODE_STEPS and physics <= MAX_EPISODE_PHYSICS_STEPS:
            return
        duration = episode_duration(spec)
        if self.scenario == "static":
            causes = "static_duration, physics_dt and control_substeps"
        elif self.scenario == "victoria_park":
            causes = "victoria_park_window, victoria_park_scale, leader_speed and physics_dt"
        else:
            causes = "leader_speed, hold_time, tail_time and physics_dt"
        raise ValueError(
            f"the {self.scenario} episode would last {duration:.4g} s = {steps:.4g} env steps of "
            f"{self.control_dt:g} s ({physics:.4g} physics steps of {self.physics_dt:g} s), more "
            f"than MAX_EPISODE_STEPS = {MAX_EPISODE_STEPS} or MAX_EPISODE_PHYSICS_STEPS = "
            f"{MAX_EPISODE_PHYSICS_STEPS}; change {causes}")

    @property
    def body_radius(self) -> float:
        """The followers' body disc in contact and sensing [m]: ``world.body_radius``, or half
        ``collision_distance`` (bodies touch where the thesis's collision distance is)."""
        radius = self.world.body_radius
        return 0.5 * self.collision_distance if radius is None else radius

    @property
    def circumradius(self) -> float:
        """r = L / (2 sin(pi/n)), thesis (4.12) / SPEC §3.4 [m]."""
        return self.formation_side / (2.0 * math.sin(math.pi / self.n_followers))

    @property
    def start_ring_radius(self) -> float:
        """rho [m], the radius of the start ring (SPEC §7.1): ``start_radius``, or the ring
        whose neighbours are ``collision_distance + start_jitter`` apart if that is larger."""
        spaced = ((self.collision_distance + self.start_jitter)
                  / (2.0 * math.sin(math.pi / self.n_followers)))
        return max(self.start_radius, spaced)

    @property
    def formation_extent(self) -> float:
        """``r + rho + max(1 m, rho + collision_distance)`` [m] with rho the
        :attr:`start_ring_radius`: how far from the leader a follower is expected to be (the
        start ring's centre lies ~1 m from the leader's start, farther for a grown ring,
        SPEC §7.1); ``r + start_radius + 1 m`` for n = 3..5 with the defaults."""
        rho = self.start_ring_radius
        return self.circumradius + rho + max(1.0, rho + self.collision_distance)

    @property
    def derived_position_limit(self) -> float:
        """The default ``observation_position_limit`` [m]:
        ``max(OBSERVATION_POSITION_FLOOR, OBSERVATION_POSITION_MARGIN * formation_extent)``."""
        return max(OBSERVATION_POSITION_FLOOR,
                   OBSERVATION_POSITION_MARGIN * self.formation_extent)

    @property
    def center_gain(self) -> float:
        """K_c of the reward's potential [N/m] (``potential.center_gain``)."""
        return self.potential.center_gain

    @property
    def agent_gain(self) -> float:
        """K_a of the reward's potential [N/m] (``potential.agent_gain``)."""
        return self.potential.agent_gain

    @property
    def control_dt(self) -> float:
        """Duration of one env step [s]."""
        return self.physics_dt * self.control_substeps

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(f"follower_{i}" for i in range(self.n_followers))

    @property
    def reactive(self) -> bool:
        """The leader is reactive (``leader_mode="reactive"``): the step re-times it."""
        return self.leader_mode == "reactive"

    @property
    def agent_leader(self) -> bool:
        """The leader is an agent (``leader_mode="agent"``): its commands drive the car."""
        return self.leader_mode == "agent"

    @property
    def reactive_rate_step(self) -> float:
        """Largest change of the reactive leader's rate r per env step, ``control_dt /
        ramp_time``."""
        return self.control_dt / self.ramp_time

    @property
    def fleet_management(self) -> bool:
        """Some fleet management feature is on (``fleet`` is not the default): the step then
        reads the follower statuses, slots and held leader messages."""
        return not self.fleet.is_default


#: Flat keyword arguments of the nested blocks' fields: ``center_gain=...`` sets
#: ``potential.center_gain``.
NESTED_KEYWORDS = {"center_gain": "potential", "agent_gain": "potential",
                   **{name.name: "fleet" for name in fields(FleetManagement)},
                   **{name.name: "world" for name in fields(ObstacleWorld)}}


def make_config(config: FleetConfig | None = None, task: str | None = None,
                **overrides: Any) -> FleetConfig:
    """Build a :class:`FleetConfig` from keyword arguments (``TypeError`` on unknown keys).

    ``task``: a named task of :data:`fleet_env.presets.TASKS`, whose overrides apply first
    (the other keywords override them in turn).

    Keywords are the fields of :class:`FleetConfig` and the flat names of
    :data:`NESTED_KEYWORDS` (``center_gain``, ``agent_gain``), which replace that field of
    the nested block (of ``config``'s, or of the one passed in the same call). A derived
    ``observation_position_limit`` of ``config`` is derived again for the new fields.
    """
    overrides = {**task_overrides(task), **overrides}
    names = {f.name for f in fields(FleetConfig)}
    unknown = sorted(set(overrides) - names - set(NESTED_KEYWORDS))
    if unknown:
        raise TypeError(f"unknown config field(s) {unknown}; valid fields: "
                        f"{sorted(names | set(NESTED_KEYWORDS))}")
    if config is not None and not isinstance(config, FleetConfig):
        raise TypeError(f"config must be a FleetConfig, got {type(config).__name__}")
    # Lists (e.g. from JSON or a command line) are accepted where tuples are expected.
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    for key in [k for k in overrides if k in NESTED_KEYWORDS]:
        block = NESTED_KEYWORDS[key]
        if block in overrides:
            nested = overrides[block]
        elif config is not None:
            nested = getattr(config, block)
        else:
            nested = FleetConfig.__dataclass_fields__[block].default_factory()
        overrides[block] = replace(nested, **{key: overrides.pop(key)})
    if config is None:
        return FleetConfig(**overrides)
    if ("observation_position_limit" not in overrides
            and config.observation_position_limit == config.derived_position_limit):
        overrides["observation_position_limit"] = None   # derived: derive it again
    return replace(config, **overrides)
