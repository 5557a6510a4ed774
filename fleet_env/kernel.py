"""The fused, compiled step of the batched core (numba): substeps, observations, rewards, metrics.

One call advances ``B`` environments x ``N`` followers by one control period and evaluates
everything a view needs, writing into caller-owned arrays. It computes, value for value, what
the pure-numpy reference functions compute (composed in :mod:`fleet_env.reference`, which the
tests compare against this kernel):

* physics, SPEC §1.3-§1.4: :func:`fleet_env.dynamics.rk4_step` of
  :func:`fleet_env.dynamics.state_derivative` held over ``control_substeps`` (zero-order-hold
  torques, clipped to the wheel limit first), with the counter-based disturbance noise of
  :mod:`fleet_env.noise`;
* observations, :func:`fleet_env.tasks.build_observations` (k nearest neighbours by a stable
  selection, so ties go to the lower follower index);
* rewards, :func:`fleet_env.tasks.compute_rewards` (the once-counted potential shares of
  SPEC §3.1, effort, collisions);
* metrics, :func:`fleet_env.formation.formation_errors` (SPEC §7.3) and the kinetic energy.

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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# The kernel reproduces noise.counter_normals bit for bit, so it shares that module's constants.
from fleet_env.noise import _COUNTER_STRIDE, _GOLDEN, _MIX1, _MIX2, _TO_UNIT
from fleet_env.tasks import TABLE_COLUMNS

# ---------------------------------------------------------------- scalar parameter vector
# Configuration scalars travel as one float64 vector (fewer arguments to dispatch per call).
P_DT = 0                 # physics_dt [s]
P_CONTROL_DT = 1         # control period [s]
P_SUBSTEPS = 2           # RK4 steps per control period
P_OFFSET = 3             # d [m]
P_WHEEL_RADIUS = 4       # r_w [m]
P_HALF_AXLE = 5          # R [m]
P_SMOOTHING = 6          # eps of tanh(nu/eps)
P_TORQUE_LIMIT = 7       # |tau_k| bound [N m]
P_RADIUS = 8             # circumradius r [m]
P_SIDE = 9               # L [m]
P_CENTER_GAIN = 10       # K_c [N/m]
P_AGENT_GAIN = 11        # K_a [N/m]
P_POTENTIAL_WEIGHT = 12
P_EFFORT_WEIGHT = 13
P_COLLISION_DISTANCE = 14
P_COLLISION_PENALTY = 15
P_SENSING_RANGE = 16     # S_r [m]
P_NOISE_STD_V = 17       # white disturbance noise std [N]
P_NOISE_STD_W = 18       # [N m]
P_N_STEPS = 19           # episode length in env steps (truncation)
P_TERMINATE = 20         # 1.0: end the episode at the first collision
P_PLANT_ACTIVE = 21      # 1.0: friction and disturbance terms are present (SPEC §1.4)
P_RUNAWAY = 22           # |v| [m/s] or |omega| [rad/s] above this ends the episode
N_SCALARS = 23
# After the scalars: the shape-fit rotations [cos, sin](2 pi k / N) for k < N (2N values), then
# the observation Box bounds low (obs_size values) and high (obs_size values), all float32
# values stored exactly in float64. See :func:`kernel_params`.

# status codes returned by run_*: (code, env, agent, component)
OK = 0
NONFINITE_TORQUE = 1     # (env, agent, component) of the first non-finite torque
PAST_EPISODE_DATA = 2    # (env, step, -1): an advancing env has no leader data for the next step
BAD_ESTIMATE_INDEX = 3   # (env, index, -1)
DIVERGED = 4             # (number of envs with a non-finite state, -1, -1)

# env modes
SKIP, EVALUATE, ADVANCE = 0, 1, 2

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
N_COLUMNS = len(TABLE_COLUMNS)

_TWO_PI = 2.0 * np.pi
AGENTS_PER_CHUNK = 256   # the physics scratch of a chunk stays in L1/L2 cache


def kernel_params(scalars: dict[int, float], rotations: np.ndarray, low: np.ndarray,
                  high: np.ndarray) -> np.ndarray:
    """The parameter vector: ``scalars`` (P_* index -> value, all N_SCALARS of them), the
    rotations (N, 2) and the observation bounds (obs_size,) each."""
    if sorted(scalars) != list(range(N_SCALARS)):
        raise ValueError(f"kernel parameters need every index 0..{N_SCALARS - 1}")
    head = np.empty(N_SCALARS)
    head[list(scalars)] = list(scalars.values())
    return np.concatenate((head, np.asarray(rotations, dtype=np.float64).reshape(-1),
                           np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)))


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
 S_KW, S_AX, S_AY, S_AT, S_AV, S_AW, S_R0, S_R1, S_N0, S_N1) = range(24)
SCRATCH_ROWS = 24
# RK4 stages: offset of the stage point (x + c k_prev) and weight in the final sum.
_STAGE_OFFSET = (0.0, 0.5, 0.5, 1.0)
_STAGE_WEIGHT = (1.0, 2.0, 2.0, 1.0)


@njit(cache=True, error_model="numpy")
def _gather(start, stop, exact, state, torques, modes, mass, inertia, prm, sc, env_exact):
    """Copy the advancing envs of ``[start, stop)`` whose trig path is ``exact`` (headings
    beyond REDUCED_TRIG_LIMIT, ``env_exact``) into the scratch rows; return the number of
    agents."""
    n = state.shape[1]
    limit = prm[P_TORQUE_LIMIT]
    r_w = prm[P_WHEEL_RADIUS]
    half_axle = prm[P_HALF_AXLE]
    a = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        for i in range(n):
            tau0 = _clip(torques[b, i, 0], limit)
            tau1 = _clip(torques[b, i, 1], limit)
            sc[S_X, a] = state[b, i, 0]
            sc[S_Y, a] = state[b, i, 1]
            sc[S_TH, a] = state[b, i, 2]
            sc[S_V, a] = state[b, i, 3]
            sc[S_W, a] = state[b, i, 4]
            # B_bar tau of SPEC §1.3 (dynamics.generalized_forces)
            sc[S_F0, a] = (tau0 + tau1) / r_w
            sc[S_F1, a] = half_axle * (tau0 - tau1) / r_w
            sc[S_MASS, a] = mass[b, i]
            sc[S_INERTIA, a] = inertia[b, i]
            for row in (S_N0, S_N1, S_R0, S_R1, S_KT, S_KV, S_KW, S_AX, S_AY, S_AT, S_AV, S_AW):
                sc[row, a] = 0.0
            a += 1
    return a


@njit(cache=True, error_model="numpy")
def _mark_exact_trig(start, stop, state, env_exact):
    """env_exact[b - start]: some heading of env b is beyond REDUCED_TRIG_LIMIT (or NaN)."""
    for b in range(start, stop):
        exact = False
        for i in range(state.shape[1]):
            if not abs(state[b, i, 2]) <= REDUCED_TRIG_LIMIT:
                exact = True
        env_exact[b - start] = exact


@njit(cache=True, error_model="numpy")
def _scatter(start, stop, exact, state, step_index, modes, sc, env_exact):
    """Write the integrated scratch back, advance the step counters; return the number of
    envs whose state is no longer finite."""
    n = state.shape[1]
    a = 0
    bad = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        finite = True
        for i in range(n):
            state[b, i, 0] = sc[S_X, a]
            state[b, i, 1] = sc[S_Y, a]
            state[b, i, 2] = sc[S_TH, a]
            state[b, i, 3] = sc[S_V, a]
            state[b, i, 4] = sc[S_W, a]
            for c in range(5):
                finite = finite and math.isfinite(state[b, i, c])
            a += 1
        step_index[b] += 1
        if not finite:
            bad += 1
    return bad


@njit(cache=True, error_model="numpy")
def _resistance(start, stop, exact, j, stage, state, step_index, modes, viscous, coulomb,
                amplitude, keys, prm, sc, env_exact):
    """Noise (at stage 0) and F_bar(nu) + tau_d(t) + noise of SPEC §1.4 at the stage point
    (:func:`fleet_env.dynamics.friction`, :func:`~fleet_env.dynamics.disturbance`), per agent:
    transcendental, so kept out of the vectorized loops."""
    n = state.shape[1]
    dt = prm[P_DT]
    substeps = int(prm[P_SUBSTEPS])
    eps = prm[P_SMOOTHING]
    std_v = prm[P_NOISE_STD_V]
    std_w = prm[P_NOISE_STD_W]
    noisy = std_v > 0.0 or std_w > 0.0
    active = prm[P_PLANT_ACTIVE] != 0.0
    a = 0
    for b in range(start, stop):
        if modes[b] != ADVANCE or env_exact[b - start] != exact:
            continue
        t = step_index[b] * prm[P_CONTROL_DT] + j * dt
        if stage == 1 or stage == 2:
            t = t + 0.5 * dt
        elif stage == 3:
            t = t + dt
        seed = np.uint64(0)
        if noisy and stage == 0:
            counter = np.uint64(step_index[b] * substeps + j)
            seed = _splitmix64(keys[b]) ^ (counter * _COUNTER_STRIDE)
        disturbance_v = math.sin(0.5 * t)
        disturbance_w = math.sin(0.7 * t + 1.0)
        for i in range(n):
            if noisy and stage == 0:
                sc[S_N0, a] = std_v * _normal(seed, 2 * i, 2 * n)
                sc[S_N1, a] = std_w * _normal(seed, 2 * i + 1, 2 * n)
            if active:
                v = sc[S_VS, a]
                w = sc[S_WS, a]
                sc[S_R0, a] = ((viscous[b, i, 0] * v + coulomb[b, i, 0] * math.tanh(v / eps))
                               + amplitude[b, i, 0] * disturbance_v + sc[S_N0, a])
                sc[S_R1, a] = ((viscous[b, i, 1] * w + coulomb[b, i, 1] * math.tanh(w / eps))
                               + amplitude[b, i, 1] * disturbance_w + sc[S_N1, a])
            else:
                sc[S_R0, a] = sc[S_N0, a]
                sc[S_R1, a] = sc[S_N1, a]
            a += 1


@njit(cache=True, inline="always", error_model="numpy")
def _stage_loop(count, stage, exact, prm, sc):
    """RK4 stage ``stage`` for ``count`` agents: the stage point ``X + c dt k_prev`` (c = 0
    for the first stage, whose k_prev rows hold finite values), the SPEC §1.3 derivative there
    (:func:`fleet_env.dynamics.state_derivative`) added to the weighted sum. Branch-free over
    agents so that LLVM vectorizes it; ``exact`` is a compile-time constant of the callers."""
    dt = prm[P_DT]
    d = prm[P_OFFSET]
    c = _STAGE_OFFSET[stage] * dt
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


@njit(cache=True, error_model="numpy")
def _stage_point(count, stage, prm, sc):
    """(v, omega) at the stage point, for the friction of the unknown plant."""
    c = _STAGE_OFFSET[stage] * prm[P_DT]
    for a in range(count):
        sc[S_VS, a] = sc[S_V, a] + c * sc[S_KV, a]
        sc[S_WS, a] = sc[S_W, a] + c * sc[S_KW, a]


@njit(cache=True, inline="always", error_model="numpy")
def _update(count, prm, sc):
    """X <- X + dt/6 (k1 + 2 k2 + 2 k3 + k4), and clear the sums for the next substep."""
    sixth = prm[P_DT] / 6.0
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
def _integrate(start, stop, exact, count, state, step_index, modes, viscous, coulomb,
               amplitude, keys, prm, sc, env_exact):
    """``control_substeps`` RK4 steps of the ``count`` gathered agents (SPEC §1.3,
    zero-order-hold torques)."""
    plant_terms = (prm[P_PLANT_ACTIVE] != 0.0 or prm[P_NOISE_STD_V] > 0.0
                   or prm[P_NOISE_STD_W] > 0.0)
    for j in range(int(prm[P_SUBSTEPS])):
        for stage in range(4):
            if plant_terms:
                _stage_point(count, stage, prm, sc)
                _resistance(start, stop, exact, j, stage, state, step_index, modes, viscous,
                            coulomb, amplitude, keys, prm, sc, env_exact)
            _stage_loop(count, stage, exact, prm, sc)
        _update(count, prm, sc)


# One compiled copy per trig path: ``exact`` is a constant inside each, so the agent loops
# carry no branch on it and vectorize.
@njit(cache=True, error_model="numpy")
def _integrate_reduced(start, stop, count, state, step_index, modes, viscous, coulomb,
                       amplitude, keys, prm, sc, env_exact):
    _integrate(start, stop, False, count, state, step_index, modes, viscous, coulomb,
               amplitude, keys, prm, sc, env_exact)


@njit(cache=True, error_model="numpy")
def _integrate_libm(start, stop, count, state, step_index, modes, viscous, coulomb, amplitude,
                    keys, prm, sc, env_exact):
    _integrate(start, stop, True, count, state, step_index, modes, viscous, coulomb,
               amplitude, keys, prm, sc, env_exact)


@njit(cache=True, error_model="numpy")
def _advance_chunk(start, stop, state, step_index, torques, modes, mass, inertia, viscous,
                   coulomb, amplitude, keys, prm, sc, env_exact):
    """One control period for the advancing envs of ``[start, stop)`` (at most
    ``sc.shape[1]`` agents) with clipped torques. Returns the number of envs that diverged.

    Every agent's arithmetic is the same whichever chunk, lane or thread it lands in, so an
    env's trajectory does not depend on the batch it is part of."""
    bad = 0
    _mark_exact_trig(start, stop, state, env_exact)
    for exact in (False, True):
        count = _gather(start, stop, exact, state, torques, modes, mass, inertia, prm, sc,
                        env_exact)
        if count == 0:
            continue
        if exact:
            _integrate_libm(start, stop, count, state, step_index, modes, viscous, coulomb,
                            amplitude, keys, prm, sc, env_exact)
        else:
            _integrate_reduced(start, stop, count, state, step_index, modes, viscous,
                               coulomb, amplitude, keys, prm, sc, env_exact)
        bad += _scatter(start, stop, exact, state, step_index, modes, sc, env_exact)
    return bad


# ---------------------------------------------------------------- evaluation
@njit(cache=True, inline="always", error_model="numpy")
def _store(obs, b, i, s, value, prm, low):
    """float32 observation entry clipped to the Box bounds (cast first, as numpy does); the
    bounds start at ``prm[low]`` (low) and ``prm[low + obs_size]`` (high)."""
    v32 = np.float32(value)
    high = low + obs.shape[2]
    obs[b, i, s] = min(max(v32, np.float32(prm[low + s])), np.float32(prm[high + s]))


@njit(cache=True, inline="always", error_model="numpy")
def _angle_key(dy, dx):
    """A strictly increasing function of ``atan2(dy, dx)`` on (-pi, pi] with values in
    (-2, 2] (same branch cut), without a transcendental call: sorting by it gives the order
    of sorting by the angle (SPEC §7.3's angular order). (0, 0) maps to 0, like atan2."""
    if dx == 0.0 and dy == 0.0:
        return 0.0
    if dx >= 0.0:
        return dy / (dx + abs(dy))                 # [-pi/2, pi/2] -> [-1, 1]
    if dy >= 0.0:
        return 2.0 - dy / (dy - dx)                # (pi/2, pi] -> (1, 2]
    return -2.0 - dy / (-dx - dy)                  # (-pi, -pi/2) -> (-2, -1)


@njit(cache=True, error_model="numpy")
def _evaluate_env(b, state, step_index, torques, mass, inertia, est_index, est_position,
                  est_velocity, est_acceleration, est_error, leader_true, prm, obs, table,
                  ends, fscratch, iscratch):
    """Observations, reward terms, metrics and episode ends of env ``b``. Scratch:
    ``fscratch`` (N + 2, N): the distances ``||p_j - p_i||`` (rows 0..N-1), the angle keys
    (row N) and a follower's nearest distances (row N + 1); ``iscratch`` (2, N): the angular
    order (row 0) and a follower's nearest indices (row 1)."""
    n = state.shape[1]
    dist = fscratch
    angle = fscratch[n]
    near_d = fscratch[n + 1]
    order = iscratch[0]
    near_j = iscratch[1]
    rot = N_SCALARS              # rotations of the shape fit in prm
    low = N_SCALARS + 2 * n      # observation bounds in prm
    k_slots = (obs.shape[2] - 12) // 3
    k_near = min(k_slots, n - 1)
    step = step_index[b]
    row = est_index[b]
    xc = est_position[row, step, 0]
    yc = est_position[row, step, 1]
    radius = prm[P_RADIUS]
    side = prm[P_SIDE]
    kc = prm[P_CENTER_GAIN]
    ka = prm[P_AGENT_GAIN]
    limit = prm[P_TORQUE_LIMIT]
    sensing = prm[P_SENSING_RANGE]
    collide = prm[P_COLLISION_DISTANCE]
    lx = leader_true[step, 0]
    ly = leader_true[step, 1]
    d = prm[P_OFFSET]

    # pairwise distances ||p_j - p_i|| (diagonal: inf, as tasks.pair_geometry)
    for i in range(n):
        dist[i, i] = np.inf
        xi = state[b, i, 0]
        yi = state[b, i, 1]
        for j in range(i + 1, n):
            ox = state[b, j, 0] - xi
            oy = state[b, j, 1] - yi
            dij = math.sqrt(ox * ox + oy * oy)
            dist[i, j] = dij
            dist[j, i] = dij

    any_collision = False
    runaway = False
    for i in range(n):
        if (abs(state[b, i, 3]) > prm[P_RUNAWAY]) or (abs(state[b, i, 4]) > prm[P_RUNAWAY]):
            runaway = True
        xi = state[b, i, 0]
        yi = state[b, i, 1]
        dx = xi - xc
        dy = yi - yc
        d_c = math.sqrt(dx * dx + dy * dy)
        # potential share V_c(d_ci) + 1/2 sum_j V_a(d_ij), SPEC §3.1
        pair = 0.0
        nearest = np.inf
        hits = 0.0
        for j in range(n):
            if j != i:
                gap = min(dist[i, j] - side, 0.0)
                pair += 0.5 * ka * (gap * gap)
                nearest = min(nearest, dist[i, j])
                if dist[i, j] < collide:
                    hits += 1.0
        share = 0.5 * kc * ((d_c - radius) * (d_c - radius)) + 0.5 * pair
        lex = xi - lx
        ley = yi - ly
        if math.sqrt(lex * lex + ley * ley) < collide:
            hits += 1.0
        if hits > 0.0:
            any_collision = True
        raw0 = torques[b, i, 0]
        raw1 = torques[b, i, 1]
        tau0 = _clip(raw0, limit)
        tau1 = _clip(raw1, limit)
        clipped = (1.0 if tau0 != raw0 else 0.0) + (1.0 if tau1 != raw1 else 0.0)
        r_potential = -prm[P_POTENTIAL_WEIGHT] * share
        r_effort = -prm[P_EFFORT_WEIGHT] * (tau0 * tau0 + tau1 * tau1)
        r_collision = -prm[P_COLLISION_PENALTY] * hits
        v = state[b, i, 3]
        w = state[b, i, 4]
        m = mass[b, i]
        table[b, i, C_RADIUS_ERROR] = d_c - radius
        table[b, i, C_MIN_PAIR] = nearest
        table[b, i, C_ESTIMATE_ERROR] = est_error[row, step, 0]
        table[b, i, C_LEADER_NEES] = est_error[row, step, 1]
        table[b, i, C_MAP_SIZE] = est_error[row, step, 2]
        table[b, i, C_KINETIC] = 0.5 * (m * (v * v) + (inertia[b, i] + m * (d * d)) * (w * w))
        table[b, i, C_POTENTIAL_ENERGY] = share
        table[b, i, C_REWARD_POTENTIAL] = r_potential
        table[b, i, C_REWARD_EFFORT] = r_effort
        table[b, i, C_REWARD_COLLISION] = r_collision
        table[b, i, C_COLLISIONS] = hits
        table[b, i, C_CLIPPED] = clipped
        table[b, i, C_REWARD] = r_potential + r_effort + r_collision

        # observation (tasks module docstring)
        sin_t, cos_t = _sin_cos(state[b, i, 2], not abs(state[b, i, 2]) <= REDUCED_TRIG_LIMIT)
        _store(obs, b, i, 0, dx, prm, low)
        _store(obs, b, i, 1, dy, prm, low)
        _store(obs, b, i, 2, cos_t, prm, low)
        _store(obs, b, i, 3, sin_t, prm, low)
        _store(obs, b, i, 4, v, prm, low)
        _store(obs, b, i, 5, w, prm, low)
        _store(obs, b, i, 6, est_velocity[row, step, 0], prm, low)
        _store(obs, b, i, 7, est_velocity[row, step, 1], prm, low)
        _store(obs, b, i, 8, est_acceleration[row, step, 0], prm, low)
        _store(obs, b, i, 9, est_acceleration[row, step, 1], prm, low)
        # k nearest (tasks.nearest_neighbors): insertion into a sorted list of k_near;
        # strict comparisons keep the lower index first among equal distances (stable)
        count = 0
        for j in range(n):
            if j == i:
                continue
            dij = dist[i, j]
            if count == k_near and not dij < near_d[k_near - 1]:
                continue
            pos = count if count < k_near else k_near - 1
            while pos > 0 and near_d[pos - 1] > dij:
                near_d[pos] = near_d[pos - 1]
                near_j[pos] = near_j[pos - 1]
                pos -= 1
            near_d[pos] = dij
            near_j[pos] = j
            if count < k_near:
                count += 1
        for slot in range(k_slots):
            valid = slot < k_near and near_d[slot] <= sensing
            ox = 0.0
            oy = 0.0
            if valid:
                ox = state[b, near_j[slot], 0] - xi
                oy = state[b, near_j[slot], 1] - yi
            _store(obs, b, i, 10 + 2 * slot, ox, prm, low)
            _store(obs, b, i, 11 + 2 * slot, oy, prm, low)
            _store(obs, b, i, 10 + 2 * k_slots + slot, 1.0 if valid else 0.0, prm, low)
        _store(obs, b, i, 10 + 3 * k_slots, radius, prm, low)
        _store(obs, b, i, 11 + 3 * k_slots, side, prm, low)
        angle[i] = _angle_key(dy, dx)

    # SPEC §7.3 errors: followers in angular order about x_c_hat (stable insertion sort)
    for i in range(n):
        order[i] = i
    for i in range(1, n):
        current = order[i]
        a = angle[current]
        j = i - 1
        while j >= 0 and angle[order[j]] > a:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = current
    sum_re = 0.0
    sum_im = 0.0
    for k in range(n):
        f = order[k]
        zr = state[b, f, 0] - xc
        zi = state[b, f, 1] - yc
        # z_k * exp(-i 2 pi k / n)
        cr = prm[rot + 2 * k]
        ci = -prm[rot + 2 * k + 1]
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
        zr = state[b, f, 0] - xc
        zi = state[b, f, 1] - yc
        # fit_k = r exp(i (phi* + 2 pi k / n))
        fr = radius * (ur * prm[rot + 2 * k] - ui * prm[rot + 2 * k + 1])
        fi = radius * (ur * prm[rot + 2 * k + 1] + ui * prm[rot + 2 * k])
        er = zr - fr
        ei = zi - fi
        table[b, f, C_SHAPE_ERROR] = math.sqrt(er * er + ei * ei)
        sr = (state[b, nxt, 0] - xc) - zr
        si = (state[b, nxt, 1] - yc) - zi
        table[b, f, C_SPACING_ERROR] = math.sqrt(sr * sr + si * si) - side

    ended = (prm[P_TERMINATE] != 0.0 and any_collision) or runaway
    ends[0, b] = ended
    ends[1, b] = step >= prm[P_N_STEPS] and not ended


# ---------------------------------------------------------------- drivers
@njit(cache=True, error_model="numpy")
def _check(state, step_index, torques, modes, est_index, est_position):
    """Inputs of advancing envs: finite torques, leader data for the next step, valid bank
    row. Returns a status tuple (see the module constants)."""
    b_count, n = state.shape[0], state.shape[1]
    n_rows = est_position.shape[0]
    last_step = est_position.shape[1] - 1
    for b in range(b_count):
        if modes[b] == SKIP:
            continue
        if est_index[b] < 0 or est_index[b] >= n_rows:
            return BAD_ESTIMATE_INDEX, b, est_index[b], -1
        if modes[b] == ADVANCE:
            if step_index[b] >= last_step:
                return PAST_EPISODE_DATA, b, step_index[b], -1
            for i in range(n):
                for c in range(2):
                    if not math.isfinite(torques[b, i, c]):
                        return NONFINITE_TORQUE, b, i, c
        elif step_index[b] < 0 or step_index[b] > last_step:
            return PAST_EPISODE_DATA, b, step_index[b], -1
    return OK, -1, -1, -1


@njit(cache=True, error_model="numpy")
def _run_span(start, stop, state, step_index, torques, modes, mass, inertia, viscous, coulomb,
              amplitude, keys, est_index, est_position, est_velocity, est_acceleration,
              est_error, leader_true, prm, obs, table, ends):
    """Envs ``[start, stop)`` chunk by chunk (AGENTS_PER_CHUNK agents): advance, then evaluate
    while the chunk is in cache. Returns the number of diverged envs."""
    n = state.shape[1]
    chunk = max(1, min(stop - start, AGENTS_PER_CHUNK // n))
    sc = np.empty((SCRATCH_ROWS, chunk * n))
    env_exact = np.empty(chunk, dtype=np.bool_)
    fscratch = np.empty((n + 2, n))
    iscratch = np.empty((2, n), dtype=np.int64)
    bad = 0
    for first in range(start, stop, chunk):
        last = min(first + chunk, stop)
        bad += _advance_chunk(first, last, state, step_index, torques, modes, mass, inertia,
                              viscous, coulomb, amplitude, keys, prm, sc, env_exact)
        for b in range(first, last):
            if modes[b] != SKIP:
                _evaluate_env(b, state, step_index, torques, mass, inertia, est_index,
                              est_position, est_velocity, est_acceleration, est_error,
                              leader_true, prm, obs, table, ends, fscratch, iscratch)
    return bad


@njit(cache=True, error_model="numpy")
def run_serial(state, step_index, torques, modes, mass, inertia, viscous, coulomb, amplitude,
               keys, est_index, est_position, est_velocity, est_acceleration, est_error,
               leader_true, prm, obs, table, ends, spans):
    """One fused step of every env on the calling thread; see :func:`run_parallel`
    (``spans`` is accepted for the common signature and not used)."""
    status = _check(state, step_index, torques, modes, est_index, est_position)
    if status[0] != OK:
        return status
    bad = _run_span(0, state.shape[0], state, step_index, torques, modes, mass, inertia,
                    viscous, coulomb, amplitude, keys, est_index, est_position, est_velocity,
                    est_acceleration, est_error, leader_true, prm, obs, table, ends)
    if bad > 0:
        return DIVERGED, bad, -1, -1
    return OK, -1, -1, -1


@njit(cache=True, parallel=True, error_model="numpy")
def run_parallel(state, step_index, torques, modes, mass, inertia, viscous, coulomb, amplitude,
                 keys, est_index, est_position, est_velocity, est_acceleration, est_error,
                 leader_true, prm, obs, table, ends, spans):
    """One fused step of every env; the envs are split into ``spans`` contiguous spans run on
    numba's threads (the caller passes ``numba.get_num_threads()``: reading it inside compiled
    code would keep the function from being cached).

    Env ``b`` is advanced (``modes[b] == ADVANCE``: substeps, then evaluation), only evaluated
    (``EVALUATE``) or left alone (``SKIP``); the rows of skipped envs in the outputs are not
    written. Inputs are checked before anything changes; returns ``(code, a, b, c)`` with the
    module's status codes.

    Shapes: ``state`` (B, N, 5), ``step_index`` (B,), ``torques`` (B, N, 2), ``modes`` (B,)
    int8, plant arrays (B, N) and (B, N, 2), ``keys`` (B,) uint64, ``est_index`` (B,), leader
    estimate bank arrays (K, T+1, ...), ``leader_true`` (T+1, 2), ``prm`` from
    :func:`kernel_params`; outputs ``obs`` (B, N, obs_size) float32, ``table``
    (B, N, N_COLUMNS) and ``ends`` (2, B) bool (terminated, truncated).
    """
    status = _check(state, step_index, torques, modes, est_index, est_position)
    if status[0] != OK:
        return status
    b_count = state.shape[0]
    spans = max(1, min(b_count, spans))
    span = (b_count + spans - 1) // spans
    bad = 0
    for t in prange(spans):
        start = min(t * span, b_count)
        stop = min(start + span, b_count)
        bad += _run_span(start, stop, state, step_index, torques, modes, mass, inertia,
                         viscous, coulomb, amplitude, keys, est_index, est_position,
                         est_velocity, est_acceleration, est_error, leader_true, prm, obs,
                         table, ends)
    if bad > 0:
        return DIVERGED, bad, -1, -1
    return OK, -1, -1, -1
