"""The fused, compiled step of the batched core (numba): substeps, observations, rewards, metrics.

One call advances ``B`` environments x ``N`` followers by one control period and evaluates
everything a view needs, writing into caller-owned arrays. It computes, value for value, what
the pure-numpy step :class:`fleet_env.numpy_step.NumpyStep` computes from the documented
reference functions (the tests compare the two):

* physics, SPEC §1.3-§1.4: :func:`fleet_env.dynamics.rk4_step` of
  :func:`fleet_env.dynamics.state_derivative` held over ``control_substeps`` (zero-order-hold
  torques, clipped to the wheel limit first), with the counter-based disturbance noise of
  :mod:`fleet_env.noise`;
* observations, :func:`fleet_env.tasks.build_observations` (k nearest neighbours by a stable
  selection, so ties go to the lower follower index);
* rewards, :func:`fleet_env.tasks.compute_rewards` (the once-counted potential shares of
  SPEC §3.1, effort, collisions);
* metrics, :func:`fleet_env.formation.formation_errors` (SPEC §7.3) and the kinetic energy.

Inputs and outputs are named structures: :class:`KernelState`, :class:`Plant`,
:class:`LeaderBank`, :class:`KernelParams` (packed by :func:`pack_params` into one float64
vector, unpacked inside by :func:`unpack_params`) and :class:`Outputs`. The entries
:func:`run_serial` and :func:`run_parallel` take their fields flat, in the order of
:data:`ENTRY_ARGUMENTS`, and build the structures inside the compiled code: numba types a
namedtuple argument on its slow Python path (about 0.5 us per field and call), flat arrays on
its fast C path, and at B = 1 a call is a few tens of microseconds.

Floating point: no ``fastmath`` (no reassociation, no fused multiply-add contraction); the
operations follow the reference's order, so the results agree with it to a few ulp. What
differs only by rounding: sin/cos of headings come from :func:`_sincos` (a branch-free
reduction and polynomial within 2 ulp of libm, which lets LLVM vectorize the RK4 stages over
agents; libm is used for headings beyond ``REDUCED_TRIG_LIMIT``); the fitted polygon's rotation
``exp(i phi*)`` is ``S / |S|`` instead of ``exp(i angle(S))`` and its vertices are rotated by a
precomputed ``exp(i 2 pi k / n)``. ``error_model="numpy"``: IEEE division, no Python
zero-division branch (none can occur: masses and inertias are validated > 0).

Layout: robots do not interact within a control period, so the physics runs as a structure of
arrays over a chunk of envs' agents (a few hundred, kept in a per-thread scratch so no
temporary grows with ``B``); each agent's arithmetic is the same in whatever chunk, vector lane
or thread it runs, so an env's results do not depend on the batch around it. Each chunk is then
evaluated env by env (its ``N x N`` distances in scratch). :func:`run_parallel` gives each of
numba's threads a contiguous span of envs; :func:`run_serial` does the same work on the calling
thread, for batches where waking threads costs more than it saves.

Fleet management (docs/fleet_management.md), read only with ``params.fleet``: a follower's
``status`` (absent and failed robots are not integrated; absent ones are not in the world),
its assigned slot (``slot_offsets`` in the leader's body frame, used in slot mode of
``formation``) and the step of the leader message it holds (``message_step``, advanced by
:func:`_receive_messages` after each step; its observation reads the bank at that step, its
reward and metrics at the env's). The followers' obstacle sensor (``params.sensor``) is the
last observation block, written by :mod:`fleet_env.world.kernel_sensor`.

Obstacles (``params.contact``, docs/obstacles.md): ``obstacles`` (B, M, 3) discs held over
the step, an argument of their own (``discs`` inside; one more array in :class:`KernelState`
made the plain task's step 1.3x slower). Each control period first screens which envs have a
follower within reach of an obstacle or another follower (:func:`_screen_contacts`); in
those, every RK4 stage adds the spring-damper contact forces at the stage point
(:func:`_contact_stage`) to the resistance rows. The obstacle columns and the sensor block
are written per chunk, around the per-env evaluation (:func:`_obstacle_chunk`,
:func:`_sensor_chunk`), so that the plain task's evaluation loop carries none of it.

The reactive leader (``params.reactive``, docs/reactive_leader.md): an advancing env first
steps its leader clock by the rate law (:func:`_advance_clock`); the bank re-timed at the
clock is written into a one-row, one-step bank of the thread (:func:`_retime_into`), which the
env's evaluation then reads at row 0, step 0 in place of the bank at its step. Both are per
env, not per follower; the scripted evaluation reads the bank as before.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

# The kernel reproduces noise.counter_normals bit for bit, so it shares that module's constants.
from fleet_env.leader_clock import CLOCK, ERROR, RATE, RATE_CHANGE, STOPPED
from fleet_env.noise import _COUNTER_STRIDE, _GOLDEN, _MIX1, _MIX2, _TO_UNIT
from fleet_env.tasks import TABLE_COLUMNS
from fleet_env.world.contact import FAR_CLEARANCE
from fleet_env.world.kernel_sensor import insert_nearest, write_lidar, write_nearest


# ---------------------------------------------------------------- structures
class KernelState(NamedTuple):
    """What the world is, updated in place by an advancing step (B envs, N followers)."""

    follower_states: np.ndarray   # (B, N, 5) [x, y, theta, v, omega] [m, m, rad, m/s, rad/s]
    step_index: np.ndarray        # (B,) int64, env steps since the reset
    noise_keys: np.ndarray        # (B,) uint64 keys of the disturbance noise (fleet_env.noise)
    estimate_index: np.ndarray    # (B,) int64 row of the leader estimate bank
    # fleet management (read only with KernelParams.fleet; docs/fleet_management.md)
    status: np.ndarray            # (B, N) int8 ABSENT / LIVE / FAILED
    slot_offsets: np.ndarray      # (B, N, 2) assigned slot, leader body frame [m]
    formation: np.ndarray         # (B, 2) [slot mode (1.0) or polygon (0.0), polygon r [m]]
    message_step: np.ndarray      # (B, N) int64 step of the leader message each one holds
    next_event: np.ndarray        # (B,) int64 step of the env's next fleet event
    # the reactive leader (read only with KernelParams.reactive; fleet_env.leader_clock)
    leader_clock: np.ndarray      # (B, CLOCK_SIZE) clock, rate, rate change, error, stopped


class Plant(NamedTuple):
    """The true plant per robot, SPEC §1.3-§1.4 (the arrays of dynamics.PlantParams)."""

    mass: np.ndarray                   # (B, N) m [kg]
    inertia: np.ndarray                # (B, N) I [kg m^2]
    viscous: np.ndarray                # (B, N, 2) viscous friction of (v, omega)
    coulomb: np.ndarray                # (B, N, 2) Coulomb friction of (v, omega)
    disturbance_amplitude: np.ndarray  # (B, N, 2) amplitude of tau_d(t)


class LeaderBank(NamedTuple):
    """The ``K`` precomputed leader estimates (rows) over the episode's ``T + 1`` steps."""

    position: np.ndarray       # (K, T+1, 2) x_c_hat [m]
    velocity: np.ndarray       # (K, T+1, 2) x_c_hat_dot [m/s]
    acceleration: np.ndarray   # (K, T+1, 2) x_c_hat_ddot [m/s^2]
    reported: np.ndarray       # (K, T+1, 3) the tasks.LEADER_REPORT_KEYS columns
    heading: np.ndarray        # (K, T+1, 2) cos, sin of the estimate's heading
    true_position: np.ndarray  # (K, T+1, 2) each row's true leader track, or (1, T+1, 2) one
    #                            shared by every row [m]


class Outputs(NamedTuple):
    """Caller-owned results; rows of skipped envs are not written."""

    observations: np.ndarray   # (B, N, obs_size) float32
    table: np.ndarray          # (B, N, N_COLUMNS) float64, columns tasks.TABLE_COLUMNS
    ends: np.ndarray           # (2, B) bool: terminated, truncated


class KernelParams(NamedTuple):
    """The configuration scalars of a step and its two derived tables. Built from a
    FleetConfig by ``fleet_env.sim._kernel_params``; ``at_*`` are the first indices of the
    blocks of :class:`fleet_env.tasks.ObservationLayout`."""

    # physics, SPEC §1.3-§1.4
    physics_dt: float          # RK4 step [s]
    control_dt: float          # control period [s]
    substeps: int              # RK4 steps per control period
    offset: float              # d [m]
    wheel_radius: float        # r_w [m]
    half_axle: float           # R [m]
    coulomb_smoothing: float   # eps of tanh(nu / eps)
    torque_limit: float        # |tau_k| bound [N m]
    noise_std_v: float         # white disturbance noise std [N]
    noise_std_w: float         # [N m]
    plant_active: bool         # friction and disturbance terms present (SPEC §1.4)
    # formation potential and reward, SPEC §3.1
    radius: float              # circumradius r [m]
    side: float                # L [m]
    center_gain: float         # K_c [N/m]
    agent_gain: float          # K_a [N/m]
    potential_weight: float
    effort_weight: float
    collision_distance: float  # [m]
    collision_penalty: float
    # episode ends
    n_steps: int               # episode length in env steps (truncation)
    terminate_on_collision: bool
    runaway_speed: float       # |v| [m/s] or |omega| [rad/s] above this ends the episode
    # fleet management (docs/fleet_management.md): statuses, slots, the leader's broadcast
    fleet: bool                # the KernelState fleet arrays are in use
    link_delay: int            # broadcast delay [env steps]
    link_period: int           # a message every this many env steps
    link_dropout: float        # probability that a message is lost
    link_perfect: bool         # delay 0, no loss, every step: a follower reads the env's step
    neighbor_noise: float      # std of the sensed neighbour offsets' noise [m]
    at_slot: int               # first index of the slot block (-1: none)
    at_age: int                # index of the message age (-1: none)
    # observation (tasks.ObservationLayout)
    sensing_range: float       # S_r [m]
    n_neighbors: int           # k neighbour slots
    at_relative_position: int
    at_heading: int
    at_body_velocity: int
    at_leader_velocity: int
    at_leader_acceleration: int
    at_neighbors: int
    at_neighbor_mask: int
    at_circumradius: int
    at_side: int
    # sizes of the tables below
    n_followers: int
    obs_size: int
    # the reactive leader (docs/reactive_leader.md, fleet_env.leader_clock)
    reactive: bool             # the leader is read at its clock, not at the env's step
    resume_error: float        # formation error at or below which it aims for full pace [m]
    stop_error: float          # at or above which it stops until back to resume_error [m]
    rate_step: float           # largest change of its rate per env step
    step_limit: int            # last step an env may reach (reactive; -1: the bank's)
    # obstacles and contact (docs/obstacles.md, fleet_env.world.contact)
    contact: bool              # bodies are solid: contact forces (world.solid)
    body_radius: float         # rho_b, the followers' body disc [m]
    contact_stiffness: float   # k [N/m]
    contact_damping: float     # c_d [N s/m]
    contact_margin: float      # slack of the per-step contact screen [m]
    sensor: int                # follower sensor: SENSOR_NONE / SENSOR_LIDAR / SENSOR_NEAREST
    at_sensor: int             # first index of its observation block (-1: none)
    lidar_beams: int
    lidar_range: float         # also the nearest sensor's range [m]
    nearest_obstacles: int     # k of the nearest sensor
    # tables
    rotations: np.ndarray      # (2N,) cos, sin of 2 pi k / N interleaved (shape fit, SPEC §7.3)
    low: np.ndarray            # (obs_size,) observation Box bounds, float32 values
    high: np.ndarray           # (obs_size,)


_N_SCALARS = len(KernelParams._fields) - 3
#: The entries' arguments, in order: the fields of the structures, flat.
ENTRY_ARGUMENTS = (KernelState._fields + ("obstacles",) + Plant._fields + LeaderBank._fields
                   + ("params", "torques", "modes") + Outputs._fields + ("spans",))


def pack_params(params: KernelParams) -> np.ndarray:
    """``params`` as one float64 vector (the scalars in field order, then the tables), the
    form the entries take; :func:`unpack_params` inverts it."""
    n, size = params.n_followers, params.obs_size
    tables = [np.asarray(t, dtype=np.float64).reshape(-1)
              for t in (params.rotations, params.low, params.high)]
    if [len(t) for t in tables] != [2 * n, size, size]:
        raise ValueError(f"kernel parameter tables must have lengths (2N, obs_size, obs_size) "
                         f"= ({2 * n}, {size}, {size}), got {[len(t) for t in tables]}")
    scalars = np.array([float(v) for v in params[:_N_SCALARS]])
    return np.concatenate([scalars] + tables)


@njit(cache=True, inline="always", error_model="numpy")
def unpack_params(v):
    """The :class:`KernelParams` of a :func:`pack_params` vector (tables as views of it).
    Positions follow the field order of the class."""
    n, size = int(v[41]), int(v[42])
    s = _N_SCALARS
    return KernelParams(
        v[0], v[1], int(v[2]), v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10] != 0.0,
        v[11], v[12], v[13], v[14], v[15], v[16], v[17], v[18],
        int(v[19]), v[20] != 0.0, v[21],
        v[22] != 0.0, int(v[23]), int(v[24]), v[25], v[26] != 0.0, v[27], int(v[28]),
        int(v[29]),
        v[30], int(v[31]), int(v[32]), int(v[33]), int(v[34]), int(v[35]), int(v[36]),
        int(v[37]), int(v[38]), int(v[39]), int(v[40]),
        n, size, v[43] != 0.0, v[44], v[45], v[46], int(v[47]),
        v[48] != 0.0, v[49], v[50], v[51], v[52], int(v[53]), int(v[54]), int(v[55]), v[56],
        int(v[57]),
        v[s:s + 2 * n], v[s + 2 * n:s + 2 * n + size], v[s + 2 * n + size:s + 2 * n + 2 * size])


# status codes returned by run_*: (code, env, agent, component)
OK = 0
NONFINITE_TORQUE = 1     # (env, agent, component) of the first non-finite torque
PAST_EPISODE_DATA = 2    # (env, step, -1): an advancing env has no leader data for the next step
BAD_ESTIMATE_INDEX = 3   # (env, index, -1)
DIVERGED = 4             # (number of envs with a non-finite state, -1, -1)

# env modes
SKIP, EVALUATE, ADVANCE = 0, 1, 2
# follower sensors (KernelParams.sensor), fleet_env.world.SENSORS in order
SENSOR_NONE, SENSOR_LIDAR, SENSOR_NEAREST = 0, 1, 2
# follower statuses (KernelState.status), as fleet_env.fleet.events
ABSENT, LIVE, FAILED = 0, 1, 2
# salts of the counter-based streams derived from an env's noise key (fleet_env.noise)
LINK_SALT = np.uint64(0x6C696E6B5F6C6F73)       # which leader messages are lost (fleet.link)
NEIGHBOR_SALT = np.uint64(0x6E65696768626F72)   # the sensed neighbour offsets' noise

_C = {name: i for i, name in enumerate(TABLE_COLUMNS)}
C_RADIUS_ERROR = _C["radius_error"]
C_SPACING_ERROR = _C["spacing_error"]
C_SHAPE_ERROR = _C["shape_error"]
C_MIN_PAIR = _C["min_pair_distance"]
C_ESTIMATE_ERROR = _C["leader_estimate_error"]
C_LEADER_NEES = _C["leader_nees"]
C_MAP_SIZE = _C["map_size"]
C_KINETIC = _C["kinetic_energy"]
C_POTENTIAL_ENERGY = _C["potential_energy"]
C_REWARD_POTENTIAL = _C["reward_potential"]
C_REWARD_EFFORT = _C["reward_effort"]
C_REWARD_COLLISION = _C["reward_collision"]
C_COLLISIONS = _C["collisions"]
C_CLIPPED = _C["clipped_torques"]
C_REWARD = _C["reward"]
C_FORMATION_ERROR = _C["formation_error"]
C_LIVE = _C["live_followers"]
C_AGE = _C["broadcast_age"]
C_OBSTACLE_COLLISIONS = _C["obstacle_collisions"]
C_MIN_OBSTACLE = _C["min_obstacle_distance"]
N_COLUMNS = len(TABLE_COLUMNS)

_TWO_PI = 2.0 * np.pi
AGENTS_PER_CHUNK = 256   # the physics scratch of a chunk stays in L1/L2 cache


# ---------------------------------------------------------------- physics
# Cody-Waite reduction by pi/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): n * part is
# exact for |n| < 2^20, so the reduced argument is accurate to an ulp for |x| < 1.6e6 rad.
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01
# Headings beyond this use libm's sin/cos (an env whose robots spun 16,000 turns).
REDUCED_TRIG_LIMIT = 1.0e5
_INV_FACT = tuple(1.0 / math.factorial(k) for k in range(18))


@njit(cache=True, inline="always", error_model="numpy")
def _sincos(x):
    """(sin x, cos x) within 2 ulp of libm for |x| <= REDUCED_TRIG_LIMIT, branch-free so that
    LLVM vectorizes the loops that call it: reduction by pi/2, Taylor series to x^15 / x^16 on
    [-pi/4, pi/4] (truncation < 1e-16 there), quadrant by selects."""
    n = np.rint(x * _TWO_OVER_PI)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = r + r * z * (-_INV_FACT[3] + z * (_INV_FACT[5] + z * (-_INV_FACT[7] + z * (
        _INV_FACT[9] + z * (-_INV_FACT[11] + z * (_INV_FACT[13] + z * -_INV_FACT[15]))))))
    c = 1.0 + z * (-_INV_FACT[2] + z * (_INV_FACT[4] + z * (-_INV_FACT[6] + z * (
        _INV_FACT[8] + z * (-_INV_FACT[10] + z * (_INV_FACT[12] + z * (
            -_INV_FACT[14] + z * _INV_FACT[16])))))))
    quadrant = n - 4.0 * np.floor(n * 0.25)          # n mod 4 in {0, 1, 2, 3}
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin_r = c if odd else s
    cos_r = s if odd else c
    sin_x = -sin_r if quadrant >= 2.0 else sin_r
    cos_x = -cos_r if (quadrant == 1.0) | (quadrant == 2.0) else cos_r
    return sin_x, cos_x


@njit(cache=True, inline="always", error_model="numpy")
def _sin_cos(x, exact):
    if exact:
        return math.sin(x), math.cos(x)
    return _sincos(x)


@njit(cache=True, inline="always", error_model="numpy")
def _splitmix64(x):
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * _MIX1
    x = (x ^ (x >> np.uint64(27))) * _MIX2
    return x ^ (x >> np.uint64(31))


@njit(cache=True, inline="always", error_model="numpy")
def _unit(bits):
    """(0, 1) uniform from 64 random bits, as :func:`fleet_env.noise.counter_normals`."""
    return (np.float64(bits >> np.uint64(11)) + 0.5) * _TO_UNIT


@njit(cache=True, inline="always", error_model="numpy")
def _normal(seed, lane, size):
    """Lane ``lane`` of :func:`fleet_env.noise.counter_normals` (Box-Muller of lanes
    ``lane`` and ``size + lane``)."""
    u1 = _unit(_splitmix64(seed + np.uint64(lane)))
    u2 = _unit(_splitmix64(seed + np.uint64(size + lane)))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


@njit(cache=True, inline="always", error_model="numpy")
def _clip(value, limit):
    return min(max(value, -limit), limit)


# Rows of the per-thread physics scratch (structure of arrays over a chunk's agents).
(S_X, S_Y, S_TH, S_V, S_W, S_F0, S_F1, S_MASS, S_INERTIA, S_THS, S_VS, S_WS, S_KT, S_KV,
 S_KW, S_AX, S_AY, S_AT, S_AV, S_AW, S_R0, S_R1, S_N0, S_N1, S_XS, S_YS, S_PX, S_PY, S_CS,
 S_SN) = range(30)
SCRATCH_ROWS = 30
# A follower's contact candidates (:func:`_screen_contacts`): up to NEAR_DISCS discs listed,
# then one flag per follower from NEAR_PAIRS on.
NEAR_DISCS = 8
NEAR_PAIRS = 1 + NEAR_DISCS
# RK4 stages: offset of the stage point (x + c k_prev) and weight in the final sum.
_STAGE_OFFSET = (0.0, 0.5, 0.5, 1.0)
_STAGE_WEIGHT = (1.0, 2.0, 2.0, 1.0)


@njit(cache=True, inline="always", error_model="numpy")
def _moves(status, fleet, b, i):
    """Follower ``i`` of env ``b`` is integrated: it is live (absent and failed robots
    stand still: a failed robot's brakes hold it where it stopped). Scalars and the status
    array, not the structures: an inlined helper taking :class:`KernelState` or
    :class:`KernelParams` pays reference counts on every array in them at each call."""
    return not fleet or status[b, i] == LIVE


@njit(cache=True, error_model="numpy")
def _gather(start, stop, exact, st, plant, p, torques, modes, sc, env_exact):
    """Copy the live followers of the advancing envs of ``[start, stop)`` whose trig path is
    ``exact`` (headings beyond REDUCED_TRIG_LIMIT, ``env_exact``) into the scratch rows, with
    the clipped torques as B_bar tau of SPEC §1.3; return the number of agents.
    :func:`_resistance` and :func:`_scatter` skip the same followers (:func:`_moves`)."""
    x = st.follower_states
    n = x.shape[1]
    limit = p.torque_limit
    mass = plant.mass
    inertia = plant.inertia
    status = st.status
    fleet = p.fleet
    a = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        for i in range(n):
            if not _moves(status, fleet, b, i):
                continue
            tau0 = _clip(torques[b, i, 0], limit)
            tau1 = _clip(torques[b, i, 1], limit)
            sc[S_X, a] = x[b, i, 0]
            sc[S_Y, a] = x[b, i, 1]
            sc[S_TH, a] = x[b, i, 2]
            sc[S_V, a] = x[b, i, 3]
            sc[S_W, a] = x[b, i, 4]
            # B_bar tau of SPEC §1.3 (dynamics.generalized_forces)
            sc[S_F0, a] = (tau0 + tau1) / p.wheel_radius
            sc[S_F1, a] = p.half_axle * (tau0 - tau1) / p.wheel_radius
            sc[S_MASS, a] = mass[b, i]
            sc[S_INERTIA, a] = inertia[b, i]
            for row in (S_N0, S_N1, S_R0, S_R1, S_KT, S_KV, S_KW, S_AX, S_AY, S_AT, S_AV, S_AW,
                        S_PX, S_PY):
                sc[row, a] = 0.0
            a += 1
    return a


@njit(cache=True, error_model="numpy")
def _mark_exact_trig(start, stop, x, env_exact):
    """env_exact[b - start]: some heading of env b is beyond REDUCED_TRIG_LIMIT (or NaN)."""
    for b in range(start, stop):
        exact = False
        for i in range(x.shape[1]):
            if not abs(x[b, i, 2]) <= REDUCED_TRIG_LIMIT:
                exact = True
        env_exact[b - start] = exact


@njit(cache=True, error_model="numpy")
def _scatter(start, stop, exact, st, p, modes, sc, env_exact):
    """Write the integrated scratch back, advance the step counters and the followers'
    leader messages (:func:`_receive_messages`); return the number of envs whose state is no
    longer finite, and the number that reached their next fleet event."""
    x = st.follower_states
    status = st.status
    fleet = p.fleet
    n = x.shape[1]
    a = 0
    bad = 0
    due = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        finite = True
        for i in range(n):
            if not _moves(status, fleet, b, i):
                continue
            x[b, i, 0] = sc[S_X, a]
            x[b, i, 1] = sc[S_Y, a]
            x[b, i, 2] = sc[S_TH, a]
            x[b, i, 3] = sc[S_V, a]
            x[b, i, 4] = sc[S_W, a]
            for c in range(5):
                finite = finite and math.isfinite(x[b, i, c])
            a += 1
        st.step_index[b] += 1
        if p.fleet and not p.link_perfect:
            _receive_messages(b, st, p)
        if p.fleet and st.step_index[b] >= st.next_event[b]:
            due += 1
        if not finite:
            bad += 1
    return bad, due


@njit(cache=True, inline="always", error_model="numpy")
def _receive_messages(b, st, p):
    """The leader's broadcast reaching env ``b`` at its new step t (docs/fleet_management.md,
    :func:`fleet_env.fleet.link.receive_messages`): the message sent at ``s = t - delay``
    (sent when ``s`` is a multiple of the period) reaches follower ``i`` unless lost, with
    probability ``dropout``, by the counter-based uniform of ``(key ^ LINK_SALT, s, i)``; the
    newest received message is the one held."""
    sent = st.step_index[b] - p.link_delay
    if sent < 0 or sent % p.link_period != 0:
        return
    n = st.follower_states.shape[1]
    seed = _splitmix64(st.noise_keys[b] ^ LINK_SALT) ^ (np.uint64(sent) * _COUNTER_STRIDE)
    for i in range(n):
        if st.message_step[b, i] >= sent:
            continue
        if p.link_dropout > 0.0 and _unit(_splitmix64(seed + np.uint64(i))) < p.link_dropout:
            continue
        st.message_step[b, i] = sent


@njit(cache=True, inline="always", error_model="numpy")
def _resistance(start, stop, exact, j, stage, st, plant, p, modes, sc, env_exact):
    """Noise (at stage 0) and F_bar(nu) + tau_d(t) + noise of SPEC §1.4 at the stage point
    (:func:`fleet_env.dynamics.friction`, :func:`~fleet_env.dynamics.disturbance`), per agent:
    transcendental, so kept out of the vectorized loops. The contact forces of
    :func:`_contact_stage` are added to the same rows after it."""
    n = st.follower_states.shape[1]
    dt = p.physics_dt
    eps = p.coulomb_smoothing
    std_v = p.noise_std_v
    std_w = p.noise_std_w
    noisy = std_v > 0.0 or std_w > 0.0
    status = st.status
    fleet = p.fleet
    steps = st.step_index
    viscous = plant.viscous
    coulomb = plant.coulomb
    amplitude = plant.disturbance_amplitude
    a = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        t = steps[b] * p.control_dt + j * dt
        if stage == 1 or stage == 2:
            t = t + 0.5 * dt
        elif stage == 3:
            t = t + dt
        seed = np.uint64(0)
        if noisy and stage == 0:
            counter = np.uint64(steps[b] * p.substeps + j)
            seed = _splitmix64(st.noise_keys[b]) ^ (counter * _COUNTER_STRIDE)
        disturbance_v = math.sin(0.5 * t)
        disturbance_w = math.sin(0.7 * t + 1.0)
        for i in range(n):
            if not _moves(status, fleet, b, i):
                continue
            if noisy and stage == 0:
                sc[S_N0, a] = std_v * _normal(seed, 2 * i, 2 * n)
                sc[S_N1, a] = std_w * _normal(seed, 2 * i + 1, 2 * n)
            if p.plant_active:
                v = sc[S_VS, a]
                w = sc[S_WS, a]
                sc[S_R0, a] = ((viscous[b, i, 0] * v
                                + coulomb[b, i, 0] * math.tanh(v / eps))
                               + amplitude[b, i, 0] * disturbance_v
                               + sc[S_N0, a])
                sc[S_R1, a] = ((viscous[b, i, 1] * w
                                + coulomb[b, i, 1] * math.tanh(w / eps))
                               + amplitude[b, i, 1] * disturbance_w
                               + sc[S_N1, a])
            else:
                sc[S_R0, a] = sc[S_N0, a]
                sc[S_R1, a] = sc[S_N1, a]
            a += 1


@njit(cache=True, inline="always", error_model="numpy")
def _stage_loop(count, stage, exact, p, sc):
    """RK4 stage ``stage`` for ``count`` agents: the stage point ``X + c dt k_prev`` (c = 0
    for the first stage, whose k_prev rows hold finite values), the SPEC §1.3 derivative there
    (:func:`fleet_env.dynamics.state_derivative`) added to the weighted sum. Branch-free over
    agents so that LLVM vectorizes it; ``exact`` is a compile-time constant of the callers."""
    d = p.offset
    c = _STAGE_OFFSET[stage] * p.physics_dt
    weight = _STAGE_WEIGHT[stage]
    for a in range(count):
        th = sc[S_TH, a] + c * sc[S_KT, a]
        v = sc[S_V, a] + c * sc[S_KV, a]
        w = sc[S_W, a] + c * sc[S_KW, a]
        m = sc[S_MASS, a]
        md = m * d
        sin_t, cos_t = _sin_cos(th, exact)
        v_dot = (sc[S_F0, a] + md * (w * w) - sc[S_R0, a]) / m
        w_dot = (sc[S_F1, a] - md * v * w - sc[S_R1, a]) / (sc[S_INERTIA, a] + md * d)
        sc[S_AX, a] = sc[S_AX, a] + weight * (v * cos_t - d * w * sin_t)
        sc[S_AY, a] = sc[S_AY, a] + weight * (v * sin_t + d * w * cos_t)
        sc[S_AT, a] = sc[S_AT, a] + weight * w
        sc[S_AV, a] = sc[S_AV, a] + weight * v_dot
        sc[S_AW, a] = sc[S_AW, a] + weight * w_dot
        sc[S_KT, a] = w
        sc[S_KV, a] = v_dot
        sc[S_KW, a] = w_dot


@njit(cache=True, inline="always", error_model="numpy")
def _stage_point(count, stage, p, sc):
    """(v, omega) at the stage point, for the friction of the unknown plant."""
    c = _STAGE_OFFSET[stage] * p.physics_dt
    for a in range(count):
        sc[S_VS, a] = sc[S_V, a] + c * sc[S_KV, a]
        sc[S_WS, a] = sc[S_W, a] + c * sc[S_KW, a]


@njit(cache=True, inline="always", error_model="numpy")
def _stage_pose(count, stage, exact, p, sc):
    """For contact, at the stage point (its velocities from :func:`_stage_point`): the
    position ``X + c k_prev`` (``S_PX``/``S_PY`` hold the previous stage's ``p_dot``, which is
    the RK4 ``k`` of x and y), (cos, sin) of the heading and this stage's
    ``p_dot = S(theta) nu`` (thesis (3.5)). The RK4 stage loop itself is unchanged (it stays
    vectorized with no branch for contact)."""
    c = _STAGE_OFFSET[stage] * p.physics_dt
    d = p.offset
    for a in range(count):
        sc[S_XS, a] = sc[S_X, a] + c * sc[S_PX, a]
        sc[S_YS, a] = sc[S_Y, a] + c * sc[S_PY, a]
        sin_t, cos_t = _sin_cos(sc[S_TH, a] + c * sc[S_KT, a], exact)
        v = sc[S_VS, a]
        w = sc[S_WS, a]
        sc[S_CS, a] = cos_t
        sc[S_SN, a] = sin_t
        sc[S_PX, a] = v * cos_t - d * w * sin_t
        sc[S_PY, a] = v * sin_t + d * w * cos_t


@njit(cache=True, inline="always", error_model="numpy")
def _spring(ox, oy, reach, vx, vy, stiffness, damping):
    """The no-tension spring-damper force (fx, fy) on a body at offset ``(ox, oy)`` from the
    other's centre, touching closer than ``reach``, with relative velocity ``(vx, vy)``
    (:mod:`fleet_env.world.contact`)."""
    d2 = ox * ox + oy * oy
    if not (d2 < reach * reach and d2 > 0.0):     # apart (one test, no square root)
        return 0.0, 0.0
    dist = math.sqrt(d2)
    if not reach - dist > 0.0:
        return 0.0, 0.0
    nx = ox / dist
    ny = oy / dist
    delta_dot = -(vx * nx + vy * ny)
    f = max(stiffness * (reach - dist) + damping * delta_dot, 0.0)
    return f * nx, f * ny


@njit(cache=True, error_model="numpy")
def _contact_stage(start, stop, exact, st, discs, p, modes, sc, env_exact, env_touch, near):
    """The contact forces at the stage point of every gathered agent of the envs screened in
    (``env_touch``), as ``S^T f`` subtracted from its resistance rows
    (:func:`fleet_env.world.contact.contact_generalized_forces`): from its candidate discs,
    then from its candidate followers (``near``, :func:`_screen_contacts`; moving ones at
    their stage point, failed ones where they stand, still). The bodies left out are beyond
    reach, where the force is zero."""
    x = st.follower_states
    n = x.shape[1]
    body = p.body_radius
    status = st.status
    fleet = p.fleet
    k_c = p.contact_stiffness
    c_c = p.contact_damping
    a = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        e = b - start
        first = a
        for i in range(n):
            if _moves(status, fleet, b, i):
                a += 1
        if not env_touch[e]:
            continue
        k = first
        for i in range(n):
            if not _moves(status, fleet, b, i):
                continue
            px = sc[S_XS, k]
            py = sc[S_YS, k]
            vx = sc[S_PX, k]
            vy = sc[S_PY, k]
            fx = 0.0
            fy = 0.0
            count = near[e, i, 0]
            for c in range(discs.shape[1] if count < 0 else count):
                j = c if count < 0 else near[e, i, 1 + c]
                gx, gy = _spring(px - discs[b, j, 0], py - discs[b, j, 1],
                                 body + discs[b, j, 2], vx, vy, k_c, c_c)
                fx += gx
                fy += gy
            qx = 0.0
            qy = 0.0
            other = first
            for j in range(n):
                moving = _moves(status, fleet, b, j)
                if near[e, i, NEAR_PAIRS + j] == 0:
                    pass
                elif moving:
                    gx, gy = _spring(px - sc[S_XS, other], py - sc[S_YS, other], 2.0 * body,
                                     vx - sc[S_PX, other], vy - sc[S_PY, other], k_c,
                                     c_c)
                    qx += gx
                    qy += gy
                else:                                  # failed: braked where it is
                    gx, gy = _spring(px - x[b, j, 0], py - x[b, j, 1], 2.0 * body, vx, vy, k_c,
                                     c_c)
                    qx += gx
                    qy += gy
                if moving:
                    other += 1
            fx = fx + qx
            fy = fy + qy
            cos_t = sc[S_CS, k]
            sin_t = sc[S_SN, k]
            sc[S_R0, k] = sc[S_R0, k] - (fx * cos_t + fy * sin_t)
            sc[S_R1, k] = sc[S_R1, k] - p.offset * (fy * cos_t - fx * sin_t)
            k += 1


@njit(cache=True, error_model="numpy")
def _stage_contact(start, stop, exact, count, stage, plant_terms, st, discs, p, modes, sc,
                   env_exact, env_touch, near):
    """The contact forces of one RK4 stage into the resistance rows (zeroed first when the
    plant has no resistance of its own): the stage pose, then :func:`_contact_stage`."""
    if not plant_terms:
        for a in range(count):
            sc[S_R0, a] = 0.0
            sc[S_R1, a] = 0.0
    _stage_pose(count, stage, exact, p, sc)
    _contact_stage(start, stop, exact, st, discs, p, modes, sc, env_exact, env_touch, near)


@njit(cache=True, error_model="numpy")
def _screen_contacts(start, stop, st, discs, p, modes, env_touch, near):
    """Which bodies each live follower of env ``b`` may touch within this control period: a
    disc or another follower closer to it than they can travel,
    ``(|v| + d |omega|) control_dt + contact_margin`` (each of a pair). Per follower ``i``,
    ``near[b - start, i]`` holds the count ``c`` of its candidate discs (-1: more than
    NEAR_DISCS, every disc is visited), their indices at ``[1, 1 + c)``, and at
    ``NEAR_PAIRS + j`` whether follower ``j`` is a candidate; ``env_touch[b - start]``:
    the env has any candidate. The RK4 stages compute contact only for these (a robot can
    gain at most ~2.5 cm of travel from a standing start at full torque within a period,
    well inside the default 0.1 m margin)."""
    x = st.follower_states
    n = x.shape[1]
    body = p.body_radius
    status = st.status
    fleet = p.fleet
    for b in range(start, stop):
        e = b - start
        touch = False
        if modes[b] == ADVANCE:
            for i in range(n):
                near[e, i, 0] = 0
                for j in range(n):
                    near[e, i, NEAR_PAIRS + j] = 0
                if not _moves(status, fleet, b, i):
                    continue
                reach = ((abs(x[b, i, 3]) + p.offset * abs(x[b, i, 4])) * p.control_dt
                         + p.contact_margin)
                count = 0
                for j in range(discs.shape[1]):
                    ox = x[b, i, 0] - discs[b, j, 0]
                    oy = x[b, i, 1] - discs[b, j, 1]
                    limit = body + discs[b, j, 2] + reach
                    if ox * ox + oy * oy < limit * limit:
                        if count < NEAR_DISCS:
                            near[e, i, 1 + count] = j
                        count += 1
                near[e, i, 0] = count if count <= NEAR_DISCS else -1
                touch = touch or count > 0
                for j in range(n):
                    if j == i or (p.fleet and st.status[b, j] == ABSENT):
                        continue
                    other = ((abs(x[b, j, 3]) + p.offset * abs(x[b, j, 4])) * p.control_dt
                             + p.contact_margin)
                    ox = x[b, i, 0] - x[b, j, 0]
                    oy = x[b, i, 1] - x[b, j, 1]
                    limit = 2.0 * body + reach + other
                    if ox * ox + oy * oy < limit * limit:
                        near[e, i, NEAR_PAIRS + j] = 1
                        touch = True
        env_touch[e] = touch


@njit(cache=True, inline="always", error_model="numpy")
def _update(count, p, sc):
    """X <- X + dt/6 (k1 + 2 k2 + 2 k3 + k4), and clear the sums for the next substep."""
    sixth = p.physics_dt / 6.0
    for a in range(count):
        sc[S_X, a] = sc[S_X, a] + sixth * sc[S_AX, a]
        sc[S_Y, a] = sc[S_Y, a] + sixth * sc[S_AY, a]
        sc[S_TH, a] = sc[S_TH, a] + sixth * sc[S_AT, a]
        sc[S_V, a] = sc[S_V, a] + sixth * sc[S_AV, a]
        sc[S_W, a] = sc[S_W, a] + sixth * sc[S_AW, a]
        sc[S_AX, a] = 0.0
        sc[S_AY, a] = 0.0
        sc[S_AT, a] = 0.0
        sc[S_AV, a] = 0.0
        sc[S_AW, a] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _integrate(start, stop, exact, count, st, discs, plant, p, modes, sc, env_exact,
               env_touch, near):
    """``control_substeps`` RK4 steps of the ``count`` gathered agents (SPEC §1.3,
    zero-order-hold torques; contact forces at every stage point, docs/obstacles.md)."""
    plant_terms = p.plant_active or p.noise_std_v > 0.0 or p.noise_std_w > 0.0
    for j in range(p.substeps):
        for stage in range(4):
            if plant_terms or p.contact:
                _stage_point(count, stage, p, sc)
            if plant_terms:
                _resistance(start, stop, exact, j, stage, st, plant, p, modes, sc, env_exact)
            if p.contact:     # a call, not inlined: the plain task's loop stays as it was
                _stage_contact(start, stop, exact, count, stage, plant_terms, st, discs, p,
                               modes, sc, env_exact, env_touch, near)
            _stage_loop(count, stage, exact, p, sc)
        _update(count, p, sc)


# One compiled copy per trig path: ``exact`` is a constant inside each, so the agent loops
# carry no branch on it and vectorize.
@njit(cache=True, error_model="numpy")
def _integrate_reduced(start, stop, count, st, discs, plant, p, modes, sc, env_exact,
                       env_touch, near):
    _integrate(start, stop, False, count, st, discs, plant, p, modes, sc, env_exact, env_touch,
               near)


@njit(cache=True, error_model="numpy")
def _integrate_libm(start, stop, count, st, discs, plant, p, modes, sc, env_exact, env_touch,
                    near):
    _integrate(start, stop, True, count, st, discs, plant, p, modes, sc, env_exact, env_touch,
               near)


@njit(cache=True, error_model="numpy")
def _advance_chunk(start, stop, st, discs, plant, p, torques, modes, sc, env_exact,
                   env_touch, near):
    """One control period for the advancing envs of ``[start, stop)`` (at most
    ``sc.shape[1]`` agents) with clipped torques. Returns the numbers of envs that diverged
    and of envs that reached their next fleet event.

    Every agent's arithmetic is the same whichever chunk, lane or thread it lands in, so an
    env's trajectory does not depend on the batch it is part of."""
    bad = 0
    due = 0
    _mark_exact_trig(start, stop, st.follower_states, env_exact)
    if p.contact:
        _screen_contacts(start, stop, st, discs, p, modes, env_touch, near)
    for exact in (False, True):
        count = _gather(start, stop, exact, st, plant, p, torques, modes, sc, env_exact)
        if count == 0 and not p.fleet:      # with fleet events an env may have none live
            continue
        if count > 0 and exact:
            _integrate_libm(start, stop, count, st, discs, plant, p, modes, sc, env_exact,
                            env_touch, near)
        elif count > 0:
            _integrate_reduced(start, stop, count, st, discs, plant, p, modes, sc, env_exact,
                               env_touch, near)
        diverged, reached = _scatter(start, stop, exact, st, p, modes, sc, env_exact)
        bad += diverged
        due += reached
    return bad, due


# ---------------------------------------------------------------- the reactive leader
@njit(cache=True, inline="always", error_model="numpy")
def _lerp(a, b, w):
    return a + w * (b - a)


@njit(cache=True, inline="always", error_model="numpy")
def _retime_into(bank, row, clock, b, p, retimed):
    """Bank ``row`` re-timed at env ``b``'s clock, into row 0, step 0 of the one-step bank
    ``retimed`` (:func:`fleet_env.leader_clock.retimed_sample`: linear interpolation between
    steps floor(c) and floor(c) + 1, heading renormalised, velocity ``r p'``, acceleration
    ``r^2 p'' + r' p'``)."""
    last = bank.position.shape[1] - 1
    c = clock[b, CLOCK]
    low = min(int(math.floor(c)), last)
    high = min(low + 1, last)
    w = c - low
    rate = clock[b, RATE]
    rate_dot = clock[b, RATE_CHANGE] / p.control_dt
    true_row = row if bank.true_position.shape[0] > 1 else 0   # own track, or the shared one
    for k in range(2):
        retimed.position[0, 0, k] = _lerp(bank.position[row, low, k],
                                          bank.position[row, high, k], w)
        velocity = _lerp(bank.velocity[row, low, k], bank.velocity[row, high, k], w)
        retimed.velocity[0, 0, k] = rate * velocity
        retimed.acceleration[0, 0, k] = (rate * rate * _lerp(bank.acceleration[row, low, k],
                                                             bank.acceleration[row, high, k], w)
                                         + rate_dot * velocity)
        retimed.heading[0, 0, k] = _lerp(bank.heading[row, low, k], bank.heading[row, high, k],
                                         w)
        retimed.true_position[0, 0, k] = _lerp(bank.true_position[true_row, low, k],
                                               bank.true_position[true_row, high, k], w)
    for k in range(3):
        retimed.reported[0, 0, k] = _lerp(bank.reported[row, low, k], bank.reported[row, high, k],
                                          w)
    cos = retimed.heading[0, 0, 0]
    sin = retimed.heading[0, 0, 1]
    norm = math.sqrt(cos * cos + sin * sin)
    retimed.heading[0, 0, 0] = cos / norm
    retimed.heading[0, 0, 1] = sin / norm


@njit(cache=True, inline="always", error_model="numpy")
def _advance_clock(clock, b, last, p):
    """One env step of env ``b``'s leader clock (:func:`fleet_env.leader_clock.advance_clock`):
    the rate law on the last evaluation's formation error (latched stop at ``stop_error``,
    resume at ``resume_error``, linear between), the rate moved towards it by at most
    ``rate_step``, the clock advanced by the new rate and clamped at the bank's ``last`` step."""
    error = clock[b, ERROR]
    stopped = clock[b, STOPPED] > 0.0
    if error >= p.stop_error:
        stopped = True
    elif error <= p.resume_error:
        stopped = False
    target = 0.0
    if not stopped:
        target = min(max((p.stop_error - error) / (p.stop_error - p.resume_error), 0.0), 1.0)
    change = min(max(target - clock[b, RATE], -p.rate_step), p.rate_step)
    clock[b, RATE] = clock[b, RATE] + change
    clock[b, RATE_CHANGE] = change
    clock[b, STOPPED] = 1.0 if stopped else 0.0
    clock[b, CLOCK] = min(clock[b, CLOCK] + clock[b, RATE], float(last))


@njit(cache=True, error_model="numpy")
def _reactive_leader(b, advanced, st, bank, row, p, retimed):
    """The reactive leader of env ``b`` before its evaluation: its clock stepped (if it was
    ``advanced``), the bank re-timed at it into ``retimed``. Not inlined: the scripted
    evaluation carries only the call."""
    if advanced:
        _advance_clock(st.leader_clock, b, bank.position.shape[1] - 1, p)
    _retime_into(bank, row, st.leader_clock, b, p, retimed)


@njit(cache=True, error_model="numpy")
def _reactive_record(b, st, bank, table):
    """After env ``b``'s evaluation: its largest follower formation error (idle rows hold 0),
    which the rate law reads at the next step; returns whether its leader is at the track's
    end (the episode then ends)."""
    worst = 0.0
    for i in range(table.shape[1]):
        worst = max(worst, table[b, i, C_FORMATION_ERROR])
    st.leader_clock[b, ERROR] = worst
    return st.leader_clock[b, CLOCK] >= bank.position.shape[1] - 1


# ---------------------------------------------------------------- evaluation
# Per env (:func:`_evaluate_env`): pairwise distances, then per follower (:func:`_follower_row`)
# the potential share and reward row (SPEC §3.1), the metric row, the observation, then the
# shape fit over the angular order (SPEC §7.3) and the episode ends.
@njit(cache=True, inline="always", error_model="numpy")
def _pair_distances(x, b, dist):
    """d_ij = ||p_j - p_i|| of env ``b`` (SPEC §3.1) into ``dist`` (N, N), with an infinite
    diagonal as :func:`fleet_env.tasks.pair_geometry`."""
    n = x.shape[1]
    for i in range(n):
        dist[i, i] = np.inf
        xi = x[b, i, 0]
        yi = x[b, i, 1]
        for j in range(i + 1, n):
            ox = x[b, j, 0] - xi
            oy = x[b, j, 1] - yi
            dij = math.sqrt(ox * ox + oy * oy)
            dist[i, j] = dij
            dist[j, i] = dij


@njit(cache=True, inline="always", error_model="numpy")
def _pair_terms(dist, i, p):
    """Follower ``i``'s sums over the other followers j: ``sum_j V_a(d_ij)`` with
    ``V_a = 1/2 K_a min(d_ij - L, 0)^2`` (SPEC §3.1), the nearest ``d_ij`` and the number of
    followers closer than the collision distance."""
    pair = 0.0
    nearest = np.inf
    hits = 0.0
    for j in range(dist.shape[1]):
        if j != i:
            gap = min(dist[i, j] - p.side, 0.0)
            pair += 0.5 * p.agent_gain * (gap * gap)
            nearest = min(nearest, dist[i, j])
            if dist[i, j] < p.collision_distance:
                hits += 1.0
    return pair, nearest, hits


@njit(cache=True, inline="always", error_model="numpy")
def _potential_share(error, pair, p):
    """Follower i's share of the once-counted potential U of SPEC §3.1,
    ``1/2 K_c error^2 + 1/2 sum_j V_a(d_ij)`` (:func:`fleet_env.formation.potential_shares`):
    the centre spring ``V_c`` with ``error = d_ci - r``, or the slot spring with
    ``error = ||p_i - s_i||`` (docs/fleet_management.md)."""
    return 0.5 * p.center_gain * (error * error) + 0.5 * pair


@njit(cache=True, inline="always", error_model="numpy")
def _leader_contact(xi, yi, lx, ly, p):
    """1.0 if the follower at (xi, yi) is closer than the collision distance to the true
    leader at (lx, ly), else 0.0 (:func:`fleet_env.tasks.compute_rewards`)."""
    ex = xi - lx
    ey = yi - ly
    return 1.0 if math.sqrt(ex * ex + ey * ey) < p.collision_distance else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _reward_row(table, b, i, share, hits, touching, raw0, raw1, p):
    """Follower ``i``'s reward terms into its table row (:func:`fleet_env.tasks.compute_rewards`,
    SPEC §3.1): ``-w_U share``, ``-w_tau ||tau||^2`` of the clipped torques and
    ``-penalty x (collisions + obstacles touched)``, their sum, and the number of clipped
    torque components."""
    tau0 = _clip(raw0, p.torque_limit)
    tau1 = _clip(raw1, p.torque_limit)
    r_potential = -p.potential_weight * share
    r_effort = -p.effort_weight * (tau0 * tau0 + tau1 * tau1)
    r_collision = -p.collision_penalty * (hits + touching)
    table[b, i, C_POTENTIAL_ENERGY] = share
    table[b, i, C_REWARD_POTENTIAL] = r_potential
    table[b, i, C_REWARD_EFFORT] = r_effort
    table[b, i, C_REWARD_COLLISION] = r_collision
    table[b, i, C_COLLISIONS] = hits
    table[b, i, C_CLIPPED] = (1.0 if tau0 != raw0 else 0.0) + (1.0 if tau1 != raw1 else 0.0)
    table[b, i, C_REWARD] = r_potential + r_effort + r_collision


@njit(cache=True, error_model="numpy")
def _obstacle_chunk(start, stop, st, discs, p, modes, table):
    """Every follower's ``obstacle_collisions`` (discs its body touches) and
    ``min_obstacle_distance`` (smallest clearance, negative = penetration, at most
    FAR_CLEARANCE; FAR_CLEARANCE in an empty world) in the evaluated envs of ``[start, stop)``
    (:func:`fleet_env.world.contact.obstacle_contacts`), before :func:`_evaluate_chunk` reads
    the former into the reward. One call per chunk, outside the per-env evaluation: obstacle
    work inside it made the plain task's evaluation slower."""
    x = st.follower_states
    for b in range(start, stop):
        if modes[b] == SKIP:
            continue
        for i in range(x.shape[1]):
            touching = 0.0
            nearest = FAR_CLEARANCE
            for j in range(discs.shape[1]):
                ox = x[b, i, 0] - discs[b, j, 0]
                oy = x[b, i, 1] - discs[b, j, 1]
                gap = math.sqrt(ox * ox + oy * oy) - discs[b, j, 2] - p.body_radius
                nearest = min(nearest, gap)
                if gap < 0.0:
                    touching += 1.0
            table[b, i, C_OBSTACLE_COLLISIONS] = touching
            table[b, i, C_MIN_OBSTACLE] = nearest


@njit(cache=True, error_model="numpy")
def _sensor_chunk(start, stop, st, discs, p, modes, obs, dist, sensor_f, sensor_i):
    """The obstacle sensor's block (the observation's last) of every live follower of the
    evaluated envs of ``[start, stop)`` (:mod:`fleet_env.world.kernel_sensor`), after
    :func:`_evaluate_chunk`; ``dist`` (N, N) scratch for the pair distances (absent
    followers at infinity: not seen). Called only with a sensor."""
    x = st.follower_states
    for b in range(start, stop):
        if modes[b] == SKIP:
            continue
        _pair_distances(x, b, dist)
        _remove_absent(st, b, dist, p)
        for i in range(x.shape[1]):
            if p.fleet and st.status[b, i] != LIVE:
                continue
            if p.sensor == SENSOR_LIDAR:
                write_lidar(obs, b, i, p.at_sensor, discs, x, dist, p.lidar_beams,
                            p.lidar_range, p.body_radius, sensor_f, p.low, p.high)
            else:
                write_nearest(obs, b, i, p.at_sensor, discs, x, p.nearest_obstacles,
                              p.lidar_range, sensor_f, sensor_i, p.low, p.high)


@njit(cache=True, inline="always", error_model="numpy")
def _metric_row(table, b, i, radius_error, nearest, reported, row, step, v, w, m, inertia, p):
    """Follower ``i``'s metrics of SPEC §7.3 other than the shape fit's: radius error
    ``d_ci - r``, nearest pair distance, the leader estimate's report (bank ``reported`` at
    ``row, step``) and the kinetic energy ``1/2 (m v^2 + (I + m d^2) omega^2)``
    (:func:`fleet_env.dynamics.kinetic_energy`)."""
    d = p.offset
    table[b, i, C_RADIUS_ERROR] = radius_error
    table[b, i, C_MIN_PAIR] = nearest
    table[b, i, C_ESTIMATE_ERROR] = reported[row, step, 0]
    table[b, i, C_LEADER_NEES] = reported[row, step, 1]
    table[b, i, C_MAP_SIZE] = reported[row, step, 2]
    table[b, i, C_KINETIC] = 0.5 * (m * (v * v) + (inertia + m * (d * d)) * (w * w))


@njit(cache=True, inline="always", error_model="numpy")
def _store(obs, b, i, s, value, p):
    """float32 observation entry ``s`` clipped to the Box bounds (cast first, as numpy
    does)."""
    v32 = np.float32(value)
    obs[b, i, s] = min(max(v32, np.float32(p.low[s])), np.float32(p.high[s]))


@njit(cache=True, inline="always", error_model="numpy")
def _write_observation(obs, b, i, dx, dy, theta, v, w, vel_x, vel_y, acc_x, acc_y, radius,
                       p):
    """Follower ``i``'s own and leader blocks of :class:`fleet_env.tasks.ObservationLayout`
    (offsets ``p.at_*``): ``p_i - x_c_hat``, (cos, sin) theta_i, (v_i, omega_i), the
    leader estimate's velocity and acceleration, r and L."""
    sin_t, cos_t = _sin_cos(theta, not abs(theta) <= REDUCED_TRIG_LIMIT)
    _store(obs, b, i, p.at_relative_position, dx, p)
    _store(obs, b, i, p.at_relative_position + 1, dy, p)
    _store(obs, b, i, p.at_heading, cos_t, p)
    _store(obs, b, i, p.at_heading + 1, sin_t, p)
    _store(obs, b, i, p.at_body_velocity, v, p)
    _store(obs, b, i, p.at_body_velocity + 1, w, p)
    _store(obs, b, i, p.at_leader_velocity, vel_x, p)
    _store(obs, b, i, p.at_leader_velocity + 1, vel_y, p)
    _store(obs, b, i, p.at_leader_acceleration, acc_x, p)
    _store(obs, b, i, p.at_leader_acceleration + 1, acc_y, p)
    _store(obs, b, i, p.at_circumradius, radius, p)
    _store(obs, b, i, p.at_side, p.side, p)


@njit(cache=True, inline="always", error_model="numpy")
def _k_nearest(dist, i, k_near, near_d, near_j):
    """The ``k_near`` followers nearest to ``i`` into ``near_d`` (distances, ascending) and
    ``near_j`` (indices), as :func:`fleet_env.tasks.nearest_neighbors`: insertion into a
    sorted list whose strict comparisons keep the lower index first among equal distances
    (a stable sort)."""
    count = 0
    for j in range(dist.shape[1]):
        if j == i:
            continue
        count = insert_nearest(near_d, near_j, count, k_near, dist[i, j], j)


@njit(cache=True, inline="always", error_model="numpy")
def _write_neighbours(obs, b, i, x, near_d, near_j, k_near, seed, p, fleet):
    """The neighbour block (offsets ``p_j - p_i`` of the nearest first, zero where masked)
    and its mask (1 where a slot holds a follower within ``S_r``). With ``neighbor_noise``,
    each valid offset component gets ``neighbor_noise`` x lane ``2 (i k + slot) + c`` of the
    step's counter normals (``seed``: :func:`_neighbour_seed`)."""
    size = 2 * x.shape[1] * p.n_neighbors
    for slot in range(p.n_neighbors):
        valid = slot < k_near and near_d[slot] <= p.sensing_range
        ox = 0.0
        oy = 0.0
        if valid:
            ox = x[b, near_j[slot], 0] - x[b, i, 0]
            oy = x[b, near_j[slot], 1] - x[b, i, 1]
            if fleet and p.neighbor_noise > 0.0:
                lane = 2 * (i * p.n_neighbors + slot)
                ox += p.neighbor_noise * _normal(seed, lane, size)
                oy += p.neighbor_noise * _normal(seed, lane + 1, size)
        _store(obs, b, i, p.at_neighbors + 2 * slot, ox, p)
        _store(obs, b, i, p.at_neighbors + 2 * slot + 1, oy, p)
        _store(obs, b, i, p.at_neighbor_mask + slot, 1.0 if valid else 0.0, p)


@njit(cache=True, inline="always", error_model="numpy")
def _angle_key(dy, dx):
    """A strictly increasing function of ``atan2(dy, dx)`` on (-pi, pi] with values in
    (-2, 2] (same branch cut), without a transcendental call: sorting by it gives the order
    of sorting by the angle. The compiled twin of the angular order of
    :func:`fleet_env.formation.angular_order` (SPEC §7.3 orders the followers by polar angle
    about x_c). (0, 0) maps to 0, like atan2."""
    if dx == 0.0 and dy == 0.0:
        return 0.0
    if dx >= 0.0:
        return dy / (dx + abs(dy))                 # [-pi/2, pi/2] -> [-1, 1]
    if dy >= 0.0:
        return 2.0 - dy / (dy - dx)                # (pi/2, pi] -> (1, 2]
    return -2.0 - dy / (-dx - dy)                  # (-pi, -pi/2) -> (-2, -1)


@njit(cache=True, inline="always", error_model="numpy")
def _angular_order(keys, order, count):
    """Sort ``order[:count]`` (follower indices, ascending) by their ``keys[:count]`` (the
    :func:`_angle_key` of each, position by position), a stable insertion sort that moves
    both: SPEC §7.3's angular order about x_c, ties to the lower index."""
    for i in range(1, count):
        current = order[i]
        a = keys[i]
        j = i - 1
        while j >= 0 and keys[j] > a:
            order[j + 1] = order[j]
            keys[j + 1] = keys[j]
            j -= 1
        order[j + 1] = current
        keys[j + 1] = a


@njit(cache=True, inline="always", error_model="numpy")
def _shape_fit(x, b, order, count, rot, xc, yc, radius, slot_mode, p, table):
    """SPEC §7.3 shape and spacing errors of the ``count`` followers ``order[:count]`` of env
    ``b`` (:func:`fleet_env.formation.formation_errors`): with z_k = p_(k) - x_c in angular
    order, ``exp(i phi*) = S / |S|`` for ``S = sum_k z_k exp(-i 2 pi k / n)``; the shape error
    of follower (k) is ``|z_k - r exp(i (phi* + 2 pi k / n))|``, its spacing error
    ``|p_(k+1 mod n) - p_(k)| - L``. ``rot``: [cos, sin](2 pi k / count) interleaved. The
    polygon's formation error is its shape error (a slot shape's is set per follower)."""
    n = count
    sum_re = 0.0
    sum_im = 0.0
    for k in range(n):
        f = order[k]
        zr = x[b, f, 0] - xc
        zi = x[b, f, 1] - yc
        # z_k * exp(-i 2 pi k / n)
        cr = rot[2 * k]
        ci = -rot[2 * k + 1]
        sum_re += zr * cr - zi * ci
        sum_im += zr * ci + zi * cr
    norm = math.sqrt(sum_re * sum_re + sum_im * sum_im)
    if norm > 0.0:
        ur = sum_re / norm
        ui = sum_im / norm
    else:                      # np.angle(0) = 0
        ur = 1.0
        ui = 0.0
    for k in range(n):
        f = order[k]
        nxt = order[(k + 1) % n]
        zr = x[b, f, 0] - xc
        zi = x[b, f, 1] - yc
        # fit_k = r exp(i (phi* + 2 pi k / n))
        fr = radius * (ur * rot[2 * k] - ui * rot[2 * k + 1])
        fi = radius * (ur * rot[2 * k + 1] + ui * rot[2 * k])
        er = zr - fr
        ei = zi - fi
        table[b, f, C_SHAPE_ERROR] = math.sqrt(er * er + ei * ei)
        if not slot_mode:
            table[b, f, C_FORMATION_ERROR] = table[b, f, C_SHAPE_ERROR]
        sr = (x[b, nxt, 0] - xc) - zr
        si = (x[b, nxt, 1] - yc) - zi
        table[b, f, C_SPACING_ERROR] = math.sqrt(sr * sr + si * si) - p.side


@njit(cache=True, inline="always", error_model="numpy")
def _rotations(count, p, rot):
    """[cos, sin](2 pi k / count) interleaved: the precomputed table for all N followers,
    else computed into ``rot`` (fewer live followers)."""
    if count == p.n_followers:
        return p.rotations
    for k in range(count):
        phase = _TWO_PI * k / count
        rot[2 * k] = math.cos(phase)
        rot[2 * k + 1] = math.sin(phase)
    return rot


@njit(cache=True, inline="always", error_model="numpy")
def _episode_ends(ends, b, step, any_collision, runaway, finished, p):
    """Terminated: a collision (with ``terminate_on_collision``) or a runaway follower
    (|v| or |omega| above ``runaway_speed``), or no live follower left; truncated:
    ``n_steps`` reached, or the reactive leader at the track's end (``finished``), and not
    terminated."""
    ended = (p.terminate_on_collision and any_collision) or runaway
    ends[0, b] = ended
    ends[1, b] = (step >= p.n_steps or finished) and not ended


@njit(cache=True, inline="always", error_model="numpy")
def _slot_point(bank, row, step, ox, oy):
    """``x_c_hat + R(theta_hat) o`` of a body-frame slot offset ``o`` at bank ``row, step``,
    and the rotated offset ``R(theta_hat) o`` (world frame)."""
    c = bank.heading[row, step, 0]
    s = bank.heading[row, step, 1]
    wx = c * ox - s * oy
    wy = s * ox + c * oy
    return bank.position[row, step, 0] + wx, bank.position[row, step, 1] + wy, wx, wy


@njit(cache=True, inline="always", error_model="numpy")
def _centre_error(b, i, xi, yi, d_c, st, bank, row, step, p, fleet):
    """The centre term's error of follower ``i``: ``d_ci - r`` (the polygon, r of the env
    with fleet management) or ``||p_i - s_i||`` to its assigned slot in slot mode; and the
    radius error ``d_ci - r``. ``fleet`` is a constant of the inlined caller
    (:func:`_follower_loop`), so the thesis task's copy carries none of this."""
    radius = st.formation[b, 1] if fleet else p.radius
    if fleet and st.formation[b, 0] > 0.0:
        sx, sy, _, _ = _slot_point(bank, row, step, st.slot_offsets[b, i, 0],
                                   st.slot_offsets[b, i, 1])
        ex = xi - sx
        ey = yi - sy
        return math.sqrt(ex * ex + ey * ey), d_c - radius
    return d_c - radius, d_c - radius


@njit(cache=True, inline="always", error_model="numpy")
def _fleet_entries(obs, table, b, i, st, bank, row, step, msg, error, live, p, fleet):
    """Fleet management's columns and observation blocks of follower ``i``: its formation
    error in slot mode, the live count, the message age; the slot block
    ``[active, R(theta_hat) o_i]`` of the held message and the age entry."""
    slot_mode = fleet and st.formation[b, 0] > 0.0
    if slot_mode:
        table[b, i, C_FORMATION_ERROR] = error
    age = (step - msg) * p.control_dt
    table[b, i, C_LIVE] = live
    table[b, i, C_AGE] = age
    if p.at_slot >= 0:
        wx = 0.0
        wy = 0.0
        if slot_mode:
            _, _, wx, wy = _slot_point(bank, row, msg, st.slot_offsets[b, i, 0],
                                       st.slot_offsets[b, i, 1])
        _store(obs, b, i, p.at_slot, 1.0 if slot_mode else 0.0, p)
        _store(obs, b, i, p.at_slot + 1, wx, p)
        _store(obs, b, i, p.at_slot + 2, wy, p)
    if p.at_age >= 0:
        _store(obs, b, i, p.at_age, age, p)


@njit(cache=True, inline="always", error_model="numpy")
def _follower_row(b, i, st, plant, bank, row, step, msg, live, p, torques, out, dist, near_d,
                  near_j, seed, fleet):
    """Follower ``i`` of env ``b``: its reward and metric rows against the leader estimate of
    bank ``row`` at the env's ``step``, and its observation from the leader message of step
    ``msg`` it holds (``msg = step`` with a perfect link). Returns (collisions, runaway,
    angle key about x_c_hat). Its obstacle columns are already written
    (:func:`_obstacle_chunk`), its sensor block is written after (:func:`_sensor_chunk`)."""
    x = st.follower_states
    xi = x[b, i, 0]
    yi = x[b, i, 1]
    v = x[b, i, 3]
    w = x[b, i, 4]
    runaway = (abs(v) > p.runaway_speed) or (abs(w) > p.runaway_speed)
    dx = xi - bank.position[row, step, 0]
    dy = yi - bank.position[row, step, 1]
    d_c = math.sqrt(dx * dx + dy * dy)
    error, radius_error = _centre_error(b, i, xi, yi, d_c, st, bank, row, step, p, fleet)
    pair, nearest, hits = _pair_terms(dist, i, p)
    share = _potential_share(error, pair, p)
    true_row = row if bank.true_position.shape[0] > 1 else 0   # own track, or the shared one
    hits += _leader_contact(xi, yi, bank.true_position[true_row, step, 0],
                            bank.true_position[true_row, step, 1], p)
    touching = out.table[b, i, C_OBSTACLE_COLLISIONS]      # by _obstacle_chunk
    _reward_row(out.table, b, i, share, hits, touching, torques[b, i, 0], torques[b, i, 1], p)
    _metric_row(out.table, b, i, radius_error, nearest, bank.reported, row, step, v, w,
                plant.mass[b, i], plant.inertia[b, i], p)
    obs = out.observations
    _write_observation(obs, b, i, xi - bank.position[row, msg, 0],
                       yi - bank.position[row, msg, 1], x[b, i, 2], v, w,
                       bank.velocity[row, msg, 0], bank.velocity[row, msg, 1],
                       bank.acceleration[row, msg, 0], bank.acceleration[row, msg, 1],
                       st.formation[b, 1] if fleet else p.radius, p)
    _fleet_entries(obs, out.table, b, i, st, bank, row, step, msg, error, live, p, fleet)
    k_near = min(p.n_neighbors, x.shape[1] - 1)
    _k_nearest(dist, i, k_near, near_d, near_j)
    _write_neighbours(obs, b, i, x, near_d, near_j, k_near, seed, p, fleet)
    return hits + touching, runaway, _angle_key(dy, dx)


@njit(cache=True, inline="always", error_model="numpy")
def _idle_row(obs, table, b, i, live):
    """The row of an absent or failed follower: a zero observation and table row, but the
    env's live count (docs/fleet_management.md: what a dead agent returns)."""
    for s in range(obs.shape[2]):
        obs[b, i, s] = 0.0
    for c in range(table.shape[2]):
        table[b, i, c] = 0.0
    table[b, i, C_LIVE] = live


@njit(cache=True, inline="always", error_model="numpy")
def _remove_absent(st, b, dist, p):
    """Absent followers are not in the world: infinite distances to them (so they are no
    neighbour, no collision and no pair potential)."""
    if not p.fleet:
        return
    n = dist.shape[0]
    for j in range(n):
        if st.status[b, j] == ABSENT:
            for i in range(n):
                dist[i, j] = np.inf
                dist[j, i] = np.inf


@njit(cache=True, inline="always", error_model="numpy")
def _live_count(st, b, n, p):
    if not p.fleet:
        return n
    live = 0
    for i in range(n):
        if st.status[b, i] == LIVE:
            live += 1
    return live


@njit(cache=True, inline="always", error_model="numpy")
def _neighbour_seed(st, b, step, p):
    """The counter seed of env ``b``'s neighbour noise at ``step`` (0 without noise)."""
    if p.neighbor_noise > 0.0:
        return _splitmix64(st.noise_keys[b] ^ NEIGHBOR_SALT) ^ (np.uint64(step)
                                                                 * _COUNTER_STRIDE)
    return np.uint64(0)


@njit(cache=True, inline="always", error_model="numpy")
def _follower_loop(b, st, plant, bank, p, torques, out, dist, keys, near_d, order, near_j, step,
                   row, live, seed, fleet):
    """Every follower's row of env ``b`` (:func:`_follower_row`; an absent or failed one gets
    :func:`_idle_row`), the live ones' angle keys and indices into ``keys``/``order``.
    Returns (live count written, any collision, any runaway)."""
    any_collision = False
    runaway = False
    count = 0
    for i in range(st.follower_states.shape[1]):
        if fleet and st.status[b, i] != LIVE:
            _idle_row(out.observations, out.table, b, i, live)
            continue
        msg = st.message_step[b, i] if fleet and not p.link_perfect else step
        hits, runs_away, keys[count] = _follower_row(
            b, i, st, plant, bank, row, step, msg, live, p, torques, out, dist, near_d,
            near_j, seed, fleet)
        order[count] = i
        count += 1
        any_collision = any_collision or hits > 0.0
        runaway = runaway or runs_away
    return count, any_collision, runaway


@njit(cache=True, inline="always", error_model="numpy")
def _evaluate_env(b, advanced, st, plant, bank, p, torques, out, fscratch, iscratch, rot,
                  retimed):
    """Observations, reward terms, metrics and episode ends of env ``b`` (``advanced``: it
    was just advanced, so a reactive leader's clock steps first; the evaluation then reads the
    re-timed leader, ``retimed`` at row 0, step 0, as the bank). Scratch:
    ``fscratch`` (N + 2, N): the distances ``||p_j - p_i||`` (rows 0..N-1), the angle keys
    (row N) and a follower's nearest distances (row N + 1); ``iscratch`` (2, N): the angular
    order of the live followers (row 0) and a follower's nearest indices (row 1); ``rot``
    (2N,): the shape fit's rotations for fewer live followers."""
    x = st.follower_states
    n = x.shape[1]
    dist = fscratch[:n]
    keys = fscratch[n]
    near_d = fscratch[n + 1]
    order = iscratch[0]
    near_j = iscratch[1]
    step = st.step_index[b]
    row = st.estimate_index[b]
    leader, at = bank, step    # the leader the evaluation reads: bank, row, step
    if p.reactive:
        _reactive_leader(b, advanced, st, bank, row, p, retimed)
        leader, row, at = retimed, 0, 0
    _pair_distances(x, b, dist)
    _remove_absent(st, b, dist, p)
    live = _live_count(st, b, n, p)
    seed = _neighbour_seed(st, b, step, p)
    # one inlined copy of the follower loop per value of the constant `fleet`: the thesis
    # task's copy is the plain loop, with no fleet branch left in it
    if p.fleet:
        count, any_collision, runaway = _follower_loop(
            b, st, plant, leader, p, torques, out, dist, keys, near_d, order, near_j, at, row,
            live, seed, True)
    else:
        count, any_collision, runaway = _follower_loop(
            b, st, plant, leader, p, torques, out, dist, keys, near_d, order, near_j, at, row,
            live, seed, False)
    runaway = runaway or (p.fleet and live == 0)
    _angular_order(keys, order, count)
    _shape_fit(x, b, order, count, _rotations(count, p, rot), leader.position[row, at, 0],
               leader.position[row, at, 1], st.formation[b, 1] if p.fleet else p.radius,
               p.fleet and st.formation[b, 0] > 0.0, p, out.table)
    finished = p.reactive and _reactive_record(b, st, bank, out.table)
    _episode_ends(out.ends, b, step, any_collision, runaway, finished, p)


@njit(cache=True, error_model="numpy")
def _evaluate_chunk(start, stop, st, plant, bank, p, torques, modes, out, fscratch, iscratch,
                    rot, retimed):
    """:func:`_evaluate_env` for the envs of ``[start, stop)`` that are not skipped (one call
    per chunk: the structures are many arguments to pass per env)."""
    for b in range(start, stop):
        if modes[b] != SKIP:
            _evaluate_env(b, modes[b] == ADVANCE, st, plant, bank, p, torques, out, fscratch,
                          iscratch, rot, retimed)


# ---------------------------------------------------------------- drivers
@njit(cache=True, error_model="numpy")
def _check(st, bank, torques, modes, step_limit=-1):
    """Inputs of advancing envs: finite torques, leader data for the next step (up to
    ``step_limit`` if >= 0, the reactive episode's; else the bank's last step), valid bank
    row. Returns a status tuple (see the module constants)."""
    b_count, n = st.follower_states.shape[0], st.follower_states.shape[1]
    n_rows = bank.position.shape[0]
    last_step = bank.position.shape[1] - 1 if step_limit < 0 else step_limit
    for b in range(b_count):
        if modes[b] == SKIP:
            continue
        index = st.estimate_index[b]
        step = st.step_index[b]
        if index < 0 or index >= n_rows:
            return BAD_ESTIMATE_INDEX, b, index, -1
        if modes[b] == ADVANCE:
            if step >= last_step:
                return PAST_EPISODE_DATA, b, step, -1
            for i in range(n):
                for c in range(2):
                    if not math.isfinite(torques[b, i, c]):
                        return NONFINITE_TORQUE, b, i, c
        elif step < 0 or step > last_step:
            return PAST_EPISODE_DATA, b, step, -1
    return OK, -1, -1, -1


@njit(cache=True, error_model="numpy")
def _run_span(start, stop, st, discs, plant, bank, params, torques, modes, out):
    """Envs ``[start, stop)`` chunk by chunk (AGENTS_PER_CHUNK agents): advance, then evaluate
    while the chunk is in cache. Returns the numbers of diverged envs and of envs at their
    next fleet event. ``params`` is the
    packed vector, unpacked here: numba's parallel loops take namedtuples only when they are
    built by their class in the loop's function."""
    p = unpack_params(params)
    n = st.follower_states.shape[1]
    chunk = max(1, min(stop - start, AGENTS_PER_CHUNK // n))
    sc = np.empty((SCRATCH_ROWS, chunk * n))
    env_exact = np.empty(chunk, dtype=np.bool_)
    env_touch = np.zeros(chunk, dtype=np.bool_)
    near = np.zeros((chunk, n, NEAR_PAIRS + n), dtype=np.int64)   # contact candidates
    fscratch = np.empty((n + 2, n))
    iscratch = np.empty((2, n), dtype=np.int64)
    rot = np.empty(2 * n)
    sensor_f = np.empty(max(3 * p.lidar_beams, p.nearest_obstacles))   # the sensor's scratch
    sensor_i = np.empty(p.nearest_obstacles, dtype=np.int64)
    # the reactive leader's re-timed bank of one row and one step (per thread)
    retimed = LeaderBank(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)),
                         np.zeros((1, 1, 3)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)))
    bad = 0
    due = 0
    for first in range(start, stop, chunk):
        last = min(first + chunk, stop)
        diverged, reached = _advance_chunk(first, last, st, discs, plant, p, torques, modes, sc,
                                           env_exact, env_touch, near)
        bad += diverged
        due += reached
        _obstacle_chunk(first, last, st, discs, p, modes, out.table)
        _evaluate_chunk(first, last, st, plant, bank, p, torques, modes, out, fscratch,
                        iscratch, rot, retimed)
        if p.sensor != SENSOR_NONE:
            _sensor_chunk(first, last, st, discs, p, modes, out.observations, fscratch[:n],
                          sensor_f, sensor_i)
    return bad, due


@njit(cache=True, inline="always", error_model="numpy")
def _status(bad, due):
    """The status of a step in which ``bad`` envs diverged and ``due`` envs reached their
    next fleet event (its last field, for an OK step)."""
    if bad > 0:
        return DIVERGED, bad, -1, -1
    return OK, -1, -1, due


@njit(cache=True, error_model="numpy")
def run_serial(follower_states, step_index, noise_keys, estimate_index, status, slot_offsets,
               formation, message_step, next_event, leader_clock, obstacles, mass, inertia,
               viscous, coulomb, disturbance_amplitude, position, velocity, acceleration,
               reported, heading, true_position, params, torques, modes, observations, table,
               ends, spans):
    """One fused step of every env on the calling thread; see :func:`run_parallel`
    (``spans`` is accepted for the common signature and not used)."""
    st = KernelState(follower_states, step_index, noise_keys, estimate_index, status,
                     slot_offsets, formation, message_step, next_event, leader_clock)
    plant = Plant(mass, inertia, viscous, coulomb, disturbance_amplitude)
    bank = LeaderBank(position, velocity, acceleration, reported, heading, true_position)
    out = Outputs(observations, table, ends)
    return _step_serial(st, obstacles, plant, bank, params, torques, modes, out)


@njit(cache=True, inline="always", error_model="numpy")
def _step_serial(st, discs, plant, bank, params, torques, modes, out):
    """:func:`run_serial` on its structures: check, then every env in one span."""
    status = _check(st, bank, torques, modes, unpack_params(params).step_limit)
    if status[0] != OK:
        return status
    bad, due = _run_span(0, st.follower_states.shape[0], st, discs, plant, bank, params, torques,
                         modes, out)
    return _status(bad, due)


@njit(cache=True, parallel=True, error_model="numpy")
def run_parallel(follower_states, step_index, noise_keys, estimate_index, status, slot_offsets,
                 formation, message_step, next_event, leader_clock, obstacles, mass, inertia,
                 viscous, coulomb, disturbance_amplitude, position, velocity, acceleration,
                 reported, heading, true_position, params, torques, modes, observations, table,
                 ends, spans):
    """One fused step of every env; the envs are split into ``spans`` contiguous spans run on
    numba's threads (the caller passes ``numba.get_num_threads()``: reading it inside compiled
    code would keep the function from being cached).

    The arguments are the fields of :class:`KernelState`, :class:`Plant`,
    :class:`LeaderBank`, the :func:`pack_params` vector, the torques (B, N, 2) [N m], the
    modes (B,) int8 and the fields of :class:`Outputs` (:data:`ENTRY_ARGUMENTS`). Env ``b`` is
    advanced (``modes[b] == ADVANCE``: substeps, then evaluation), only evaluated
    (``EVALUATE``) or left alone (``SKIP``). Inputs are checked before anything changes;
    returns ``(code, a, b, c)`` with the module's status codes (an OK step: ``(OK, -1, -1,
    number of envs that reached their next fleet event)``).
    """
    st = KernelState(follower_states, step_index, noise_keys, estimate_index, status,
                     slot_offsets, formation, message_step, next_event, leader_clock)
    plant = Plant(mass, inertia, viscous, coulomb, disturbance_amplitude)
    bank = LeaderBank(position, velocity, acceleration, reported, heading, true_position)
    out = Outputs(observations, table, ends)
    status = _check(st, bank, torques, modes, unpack_params(params).step_limit)
    if status[0] != OK:
        return status
    b_count = follower_states.shape[0]
    spans = max(1, min(b_count, spans))
    span = (b_count + spans - 1) // spans
    bad = 0
    due = 0
    for t in prange(spans):
        start = min(t * span, b_count)
        stop = min(start + span, b_count)
        diverged, reached = _run_span(start, stop, st, obstacles, plant, bank, params, torques,
                                      modes, out)
        bad += diverged
        due += reached
    return _status(bad, due)
