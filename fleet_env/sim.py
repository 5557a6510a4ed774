"""The batched simulation core: ``B`` environments x ``N`` followers in contiguous arrays.

One core serves every view (PettingZoo ParallelEnv and AEC, the centralized Gymnasium env and
the vector envs): the views only convert dicts and spaces. A step advances all ``B``
environments at once in one call of the fused compiled kernel (:mod:`fleet_env.kernel`):
physics substeps, observations, rewards and metrics, with no Python loop over environments or
agents. ``backend="numpy"`` runs the pure-numpy step (:mod:`fleet_env.numpy_step`) instead.

The leader does not react to the followers, so each episode's leader estimate is computed
ahead into a bank of ``K`` rows (:meth:`FleetSimulator.set_leader_estimates`); env ``b`` reads
row ``estimate_index[b]`` at its ``step_index[b]``, an O(1) lookup per step. The leader's true
track is shared by every row for a fixed path driven on the truth (one row of
``bank.true_position``); a random path (``scenario="random"``) or an estimate-navigated leader
(``leader_navigation="estimate"``) has one true track per bank row, and
:meth:`FleetSimulator.track_of` gives an env its own. A reactive leader
(``leader_mode="reactive"``, :mod:`fleet_env.leader_clock`) is the same bank re-timed: env
``b`` reads it at its leader clock ``leader_clock[b]``, which the step advances. An agent
leader (``leader_mode="agent"``, :mod:`fleet_env.agent_leader`, one env) is driven online:
:meth:`FleetSimulator.drive_leader` writes the bank row of the next step before the step that
reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import attrgetter

import numba
import numpy as np

from fleet_env import kernel
from fleet_env.agent_leader import AgentLeader
from fleet_env.config import FleetConfig
from fleet_env.dynamics import PlantParams, sample_plant
from fleet_env.leader_clock import (
    CLOCK,
    CLOCK_SIZE,
    RATE,
    LeaderSample,
    reactive_steps,
    retimed_sample,
    scripted_sample,
    start_clock,
)
from fleet_env.leader_slam import (
    episode_estimate,
    episode_world,
    navigated_realisation,
    pooled_estimate,
    pooled_realisation,
)
from fleet_env.localization import LeaderEstimate, truth_estimate
from fleet_env.manager import FleetManager
from fleet_env.noise import draw_key
from fleet_env.numpy_step import NumpyStep
from fleet_env.paths import PathSpline, random_path
from fleet_env.scenarios import (
    LeaderParams,
    LeaderTrack,
    TrackSpec,
    drive,
    episode_steps,
    random_track,
    readonly_track,
    scenario_path,
    start_poses,
    track_for,
)
from fleet_env.tasks import (
    METRIC_KEYS,
    TABLE_COLUMNS,
    ObservationLayout,
    RewardTerms,
    observation_layout,
)
from fleet_env.world import SENSORS
from fleet_env.world.field import ObstacleField
from fleet_env.world.geometry import nearest_obstacle_points

__all__ = ["BACKENDS", "METRIC_KEYS", "FleetSimulator", "NonFiniteTorqueError", "StepResult"]

BACKENDS = ("numba", "numpy")
# Batches with fewer agents run on one thread: waking numba's workers costs more than it saves.
PARALLEL_MIN_AGENTS = 2048
#: Slack of the kernel's per-step contact screen [m] (kernel._screen_contacts).
CONTACT_MARGIN = 0.1
_COLUMN = {name: i for i, name in enumerate(TABLE_COLUMNS)}
_TORQUE_FIELDS = ("tau_right", "tau_left")


class NonFiniteTorqueError(ValueError):
    """A torque given to :meth:`FleetSimulator.step` is NaN or infinite (nothing was changed).
    ``env``, ``agent`` (follower index), ``component`` (0: tau_right, 1: tau_left) and ``value``
    say where and what.

    ``NonFiniteTorqueError(error)`` copies another instance: Gymnasium's ``AsyncVectorEnv``
    re-raises a worker's exception as ``type(error)(error)``, and pickling rebuilds it from the
    four fields, so the error reaches the main process with its type and message intact.
    """

    def __init__(self, env: int | NonFiniteTorqueError, agent: int | None = None,
                 component: int | None = None, value: float | None = None) -> None:
        if isinstance(env, NonFiniteTorqueError) and agent is None:
            env, agent, component, value = env.env, env.agent, env.component, env.value
        if agent is None or component is None or value is None:
            raise TypeError("NonFiniteTorqueError(env, agent, component, value) or "
                            "NonFiniteTorqueError(other_error)")
        self.env, self.agent, self.component, self.value = env, agent, component, value
        super().__init__(f"action of 'follower_{agent}' in env {env} has non-finite "
                         f"{_TORQUE_FIELDS[component]}: {value}")

    def __reduce__(self) -> tuple:
        return type(self), (self.env, self.agent, self.component, self.value)


@dataclass(frozen=True)
class StepResult:
    """Arrays produced by one batched step (B = envs, N = followers); fresh every step.

    ``table`` (B, N, len(TABLE_COLUMNS)) float64 holds every per-agent scalar (metrics,
    reward terms, the reward) in the columns named by :data:`fleet_env.tasks.TABLE_COLUMNS`;
    ``rewards`` and ``metrics`` are views of it.
    """

    observations: np.ndarray    # (B, N, obs_size) float32
    table: np.ndarray           # (B, N, C) float64
    ends: np.ndarray            # (2, B) bool: terminated, truncated (all agents of an env)

    @property
    def terminated(self) -> np.ndarray:
        """(B,) bool."""
        return self.ends[0]

    @property
    def truncated(self) -> np.ndarray:
        """(B,) bool."""
        return self.ends[1]

    def column(self, name: str) -> np.ndarray:
        """The (B, N) values of one table column."""
        return self.table[..., _COLUMN[name]]

    @property
    def rewards(self) -> RewardTerms:
        """Reward decomposition, (B, N) each."""
        return RewardTerms(potential=self.column("reward_potential"),
                           effort=self.column("reward_effort"),
                           collision=self.column("reward_collision"),
                           collisions=self.column("collisions").astype(np.int64),
                           potential_energy=self.column("potential_energy"))

    @property
    def metrics(self) -> dict[str, np.ndarray]:
        """METRIC_KEYS -> (B, N)."""
        return {key: self.column(key) for key in METRIC_KEYS}


def _state_field(name: str, doc: str) -> property:
    """A read-only attribute for field ``name`` of ``FleetSimulator.state``."""
    return property(attrgetter(f"state.{name}"), doc=doc)


class FleetSimulator:
    """State and step of ``num_envs`` copies of the configured fleet task.

    State arrays (:class:`fleet_env.kernel.KernelState` ``state``): ``follower_states``
    (B, N, 5) = [x, y, theta, v, omega] per follower, ``step_index`` (B,), per-env
    ``noise_keys`` and each env's row ``estimate_index`` (B,) of the leader estimate bank; the
    true plant per robot (:class:`PlantParams`, (B, N)). The arrays are updated in place (the
    attributes cannot be rebound: the kernel's inputs hold them). ``backend``: ``"numba"``
    (the compiled kernel) or ``"numpy"`` (:class:`~fleet_env.numpy_step.NumpyStep`, for
    checking).
    """

    def __init__(self, config: FleetConfig, num_envs: int = 1, backend: str = "numba") -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if config.agent_leader and num_envs != 1:
            raise ValueError(f"leader_mode='agent' runs one env per simulator (the PettingZoo "
                             f"ParallelEnv and AEC views), got num_envs={num_envs}")
        self.config = config
        self.num_envs = num_envs
        self.backend = backend
        self.n = config.n_followers
        self.radius = config.circumradius
        self._spec = TrackSpec.of(config)
        #: one true track per bank row (random paths, estimate navigation, an agent leader),
        #: else one shared
        self.per_row_tracks = (self._spec.random or config.leader_navigation == "estimate"
                               or config.agent_leader)
        self.track_steps = int(episode_steps(self._spec))
        #: the online leader of ``leader_mode="agent"`` (None otherwise)
        self.agent_leader = (AgentLeader(config, self._spec, self.track_steps)
                             if config.agent_leader else None)
        #: the last step an env may reach: the track's end, or the reactive time limit
        self.step_limit = (reactive_steps(self.track_steps, config.reactive_time_limit)
                           if config.reactive else self.track_steps)
        self.n_steps = (self.step_limit if config.max_cycles is None
                        else min(config.max_cycles, self.step_limit))
        self.layout = observation_layout(config)
        b, n = num_envs, self.n
        #: the obstacles (docs/obstacles.md): each env's discs, read by the step
        nominal = (random_track(self._spec, np.random.default_rng(0))[0] if self._spec.random
                   else track_for(self._spec))
        self.world = ObstacleField(config.world, b, nominal.position, config.control_dt)
        self.state = kernel.KernelState(
            follower_states=np.zeros((b, n, 5)), step_index=np.zeros(b, dtype=np.int64),
            noise_keys=np.zeros(b, dtype=np.uint64), estimate_index=np.zeros(b, dtype=np.int64),
            status=np.full((b, n), kernel.LIVE, dtype=np.int8),
            slot_offsets=np.zeros((b, n, 2)),
            formation=np.tile([0.0, self.radius], (b, 1)),
            message_step=np.zeros((b, n), dtype=np.int64),
            next_event=np.full(b, np.iinfo(np.int64).max, dtype=np.int64),
            leader_clock=np.tile(start_clock(), (b, 1)))
        self.manager = (FleetManager(config, self.state, self.n_steps)
                        if config.fleet_management else None)
        self._plant = PlantParams.nominal(config, (b, n))
        self._plant_arrays = kernel.Plant(*(getattr(self._plant, name)
                                            for name in kernel.Plant._fields))
        self._params = kernel.pack_params(_kernel_params(config, self.radius, self.n_steps,
                                                         self.layout, self.step_limit))
        # The bank's rows: "truth" localization shares the true track; "ekf_slam" has one row
        # per pooled realisation (filled when first drawn), or one per env with pool_size=None
        # or a random path (refilled at each reset). Rows not yet filled hold the truth of a
        # placeholder track (a random path of seed 0) and are never read.
        slam = config.slam
        if self._spec.random:
            rows = b
        else:
            rows = 1 if config.localization == "truth" else (
                b if slam.pool_size is None else slam.pool_size)
        self.set_leader_estimates([truth_estimate(nominal)] * rows,
                                  tracks=[nominal] * (rows if self.per_row_tracks else 1))
        self._filled_rows: set[int] = set()
        #: envs whose fleet events were applied in the last step (0 without fleet management)
        self.events_due = 0
        self._last_due = 0

        self._zero_torques = np.zeros((b, n, 2))
        self._advance_all = np.full(b, kernel.ADVANCE, dtype=np.int8)
        self._evaluate_all = np.full(b, kernel.EVALUATE, dtype=np.int8)
        parallel = b > 1 and b * n >= PARALLEL_MIN_AGENTS
        self._parallel = parallel and backend == "numba"
        self._numpy_step = NumpyStep(config) if backend == "numpy" else None
        self._run_kernel = kernel.run_parallel if parallel else kernel.run_serial

    follower_states = _state_field("follower_states",
                                   "(B, N, 5) [x, y, theta, v, omega] [m, m, rad, m/s, rad/s].")
    step_index = _state_field("step_index", "(B,) env steps since each env's reset.")
    noise_keys = _state_field("noise_keys", "(B,) uint64 keys of each env's disturbance noise.")
    estimate_index = _state_field("estimate_index",
                                  "(B,) each env's row of the leader estimate bank.")
    status = _state_field("status", "(B, N) int8 follower statuses: kernel.ABSENT (not yet "
                          "arrived), LIVE or FAILED (docs/fleet_management.md).")
    leader_clock = _state_field("leader_clock", f"(B, {CLOCK_SIZE}) the reactive leader's "
                                "clock rows (fleet_env.leader_clock); r = 1 and unused when "
                                "scripted.")

    @property
    def leader_progress(self) -> np.ndarray:
        """(B,) how far along its planned track each env's leader is, in [0, 1] (the reactive
        leader's clock over the track's steps; the step over them when scripted)."""
        at = self.leader_clock[:, CLOCK] if self.config.reactive else self.step_index
        return np.minimum(at / self.track_steps, 1.0)

    @property
    def leader_rate(self) -> np.ndarray:
        """(B,) each env's leader pace r in [0, 1] (1 when scripted)."""
        return self.leader_clock[:, RATE].copy()

    def leader_sample(self) -> LeaderSample:
        """What each env's followers see of the leader now (B rows): the bank at the env's
        step, or re-timed at its clock (reactive)."""
        rows = self.estimate_index
        if self.config.reactive:
            return retimed_sample(self.bank, rows, self.leader_clock, self.config.control_dt)
        return scripted_sample(self.bank, rows, self.step_index)

    @property
    def plant(self) -> PlantParams:
        """The true plant per robot, (B, N) arrays rewritten in place at resets."""
        return self._plant

    # ------------------------------------------------------------------ leader tracks
    @property
    def track(self) -> LeaderTrack:
        """Env 0's true leader track (every env's when the track is shared); see
        :meth:`track_of`."""
        return self.track_of(0)

    def track_of(self, env: int) -> LeaderTrack:
        """Env ``env``'s true leader track (its bank row's, or the shared one)."""
        return self.tracks[int(self.estimate_index[env]) if self.per_row_tracks else 0]

    def leader_poses(self, sample: LeaderSample | None = None) -> np.ndarray:
        """Each env's true leader pose now, (B, 3) [x, y, theta] [m, m, rad] (at its leader
        clock for a reactive leader, whose :meth:`leader_sample` may be passed as ``sample``
        when the caller has it)."""
        rows = self.estimate_index if self.per_row_tracks else np.zeros_like(self.estimate_index)
        if not self.config.reactive:
            heading = self._true_heading[rows, self.step_index]
            return np.concatenate((self._true_position[rows, self.step_index],
                                   heading[:, None]), axis=-1)
        clock = self.leader_clock[:, CLOCK]
        low = np.minimum(np.floor(clock).astype(np.int64), self.track_steps)
        high = np.minimum(low + 1, self.track_steps)
        w = clock - low
        a, b = self._true_heading[rows, low], self._true_heading[rows, high]
        heading = np.arctan2((1 - w) * np.sin(a) + w * np.sin(b),
                             (1 - w) * np.cos(a) + w * np.cos(b))
        if sample is None:
            sample = self.leader_sample()
        return np.concatenate((sample.true_position, heading[:, None]), axis=-1)

    def estimate_poses(self) -> np.ndarray:
        """Each env's leader estimate now, (B, 3) [x, y, theta] [m, m, rad] (at its leader
        clock for a reactive leader)."""
        if self.config.reactive:
            sample = self.leader_sample()
            heading = np.arctan2(sample.heading[:, 1], sample.heading[:, 0])
            return np.concatenate((sample.position, heading[:, None]), axis=-1)
        rows = self.estimate_index, self.step_index
        return np.concatenate((self.estimate_bank["position"][rows],
                               self.estimate_bank["heading"][rows][:, None]), axis=-1)

    # ------------------------------------------------------------------ leader estimates
    def set_leader_estimates(self, estimates: list[LeaderEstimate],
                             index: np.ndarray | None = None,
                             tracks: list[LeaderTrack] | None = None) -> None:
        """Install the bank of ``K`` precomputed leader estimates (each for the whole episode,
        length ``n_steps + 1`` of the track) and optionally every env's row ``index`` (B,)
        and the true ``tracks``: one per row where each row has its own
        (:attr:`per_row_tracks`), else one shared (default: the current ones).

        The bank (``estimate_bank``: name -> (K, T+1, ...) float64) is what every step reads;
        replace it through this method, not by assigning its arrays.
        """
        rows = self.track_steps + 1
        if not estimates:
            raise ValueError("the leader estimate bank needs at least one estimate")
        for k, estimate in enumerate(estimates):
            if len(estimate.position) != rows:
                raise ValueError(f"leader estimate {k} covers {len(estimate.position)} steps; "
                                 f"the track has {rows}")
        tracks = list(self.tracks if tracks is None else tracks)
        wanted = len(estimates) if self.per_row_tracks else 1
        if len(tracks) != wanted:
            raise ValueError(f"the bank of {len(estimates)} estimates needs {wanted} true "
                             f"track(s), got {len(tracks)}")
        self.tracks = tracks
        self._true_position = np.stack([t.position for t in tracks])   # (K or 1, T+1, 2)
        self._true_heading = np.stack([t.heading for t in tracks])
        self.estimates = list(estimates)
        self.estimate_bank = _stack_estimates(self.estimates)
        bank = self.estimate_bank
        self.bank = kernel.LeaderBank(bank["position"], bank["velocity"], bank["acceleration"],
                                      bank["reported"], bank["heading_cs"],
                                      # writable: the type of the kernel's re-timed bank
                                      self._true_position)
        # the compiled entries' leading arguments (kernel.ENTRY_ARGUMENTS), splatted per call
        self._kernel_inputs = (*self.state, self.world.discs, *self._plant_arrays, *self.bank,
                               self._params)
        if index is not None:
            index = np.asarray(index, dtype=np.int64)
            if index.shape != (self.num_envs,) or index.min() < 0 or index.max() >= len(estimates):
                raise ValueError(f"estimate index must be (num_envs,) = ({self.num_envs},) "
                                 f"ints in [0, {len(estimates)}), got {index!r}")
            self.estimate_index[:] = index
        elif self.estimate_index.max() >= len(estimates):
            raise ValueError(f"estimate_index refers to rows beyond the new bank of "
                             f"{len(estimates)}; pass index=")

    # ------------------------------------------------------------------ reset
    def reset_env(self, index: int, rng: np.random.Generator,
                  follower_poses: np.ndarray | None = None,
                  follower_velocities: np.ndarray | None = None) -> None:
        """Start a new episode in sub-environment ``index`` using ``rng`` for all sampling (a
        random path first, then the starts, the plant, the noise key, the leader's SLAM)."""
        path = (random_path(self._spec.random_path, LeaderParams().max_curvature, rng)
                if self._spec.random else None)
        start = None if path is None else np.array([*path.position(0.0),
                                                    path.tangent_angle(0.0)])
        poses = start_poses(self.config, rng, start)   # drawn even if overridden: same stream
        self.follower_states[index, :, :3] = poses if follower_poses is None else follower_poses
        self.follower_states[index, :, 3:] = 0.0 if follower_velocities is None \
            else follower_velocities
        self.step_index[index] = 0
        if self.config.dynamics == "unknown":
            self.plant.write(index, sample_plant(self.config, (self.n,), rng))
        self.noise_keys[index] = draw_key(rng)
        self.leader_clock[index] = start_clock()
        self.estimate_index[index] = self._leader_estimate_row(index, rng, path)
        if self.manager is not None:   # draws last: the rng stream above is unchanged
            self.manager.reset_env(index, rng, self._leader_pose(index))
        if self.world.size:            # after everything else, for the same reason
            self.world.reset_env(index, self.track_of(index).position, rng)

    def _leader_pose(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Env ``index``'s leader estimate now: position (2,), (cos, sin) of its heading."""
        if self.config.reactive:
            sample = retimed_sample(self.bank, self.estimate_index[index:index + 1],
                                    self.leader_clock[index:index + 1], self.config.control_dt)
            return sample.position[0], sample.heading[0]
        at = self.estimate_index[index], self.step_index[index]
        return self.estimate_bank["position"][at], self.estimate_bank["heading_cs"][at]

    def _leader_estimate_row(self, index: int, rng: np.random.Generator,
                             path: PathSpline | None) -> int:
        """Bank row of the new episode's leader estimate (SPEC §5.6 EKF-SLAM, or the truth),
        with its true track where rows have their own; ``path``: the episode's random path."""
        cfg, spec = self.config, self._spec
        estimate_nav = cfg.leader_navigation == "estimate"
        if self.agent_leader is not None:   # its row starts at rest; the steps drive it
            planned = path if spec.random else scenario_path(spec)
            self._write_estimate(index, *self.agent_leader.reset(rng, planned))
            return index
        if path is not None:           # a random path: a fresh track and estimate per episode
            if estimate_nav:
                self._write_estimate(index, *navigated_realisation(spec, path, cfg.slam, rng))
                return index
            track = readonly_track(drive(spec, LeaderParams(), path))
            if cfg.localization == "truth":
                self._write_estimate(index, track, truth_estimate(track))
            else:
                world = episode_world(spec, path, track, cfg.slam, rng)
                self._write_estimate(index, track, episode_estimate(
                    track, cfg.slam, cfg.control_dt, rng, world))
            return index
        if cfg.localization == "truth":
            return 0
        if cfg.slam.pool_size is None:
            if estimate_nav:
                self._write_estimate(index, *navigated_realisation(
                    spec, scenario_path(spec), cfg.slam, rng))
            else:
                track = self.tracks[0]
                world = episode_world(spec, scenario_path(spec), track, cfg.slam, rng)
                self._write_estimate(index, None, episode_estimate(
                    track, cfg.slam, cfg.control_dt, rng, world))
            return index
        row = int(rng.integers(cfg.slam.pool_size))
        if row not in self._filled_rows:
            if estimate_nav:
                self._write_estimate(row, *pooled_realisation(spec, cfg.slam, row))
            else:
                self._write_estimate(row, None, pooled_estimate(spec, cfg.slam, row))
            self._filled_rows.add(row)
        return row

    def _write_estimate(self, row: int, track: LeaderTrack | None,
                        estimate: LeaderEstimate) -> None:
        """Write bank row ``row``: the estimate and, where rows have their own, its track."""
        self.estimates[row] = estimate
        for name, values in _bank_row(estimate).items():
            self.estimate_bank[name][row] = values
        if track is not None and self.per_row_tracks:
            self.tracks[row] = track
            self._true_position[row] = track.position
            self._true_heading[row] = track.heading

    def drive_leader(self, speed: float, steering: float) -> float:
        """Drive the agent leader one env step with ``speed`` [m/s] and ``steering`` [rad]
        (:meth:`fleet_env.agent_leader.AgentLeader.advance`) and write its bank row at the
        next step, which the following :meth:`step` evaluates. Returns its progress [m]."""
        if self.agent_leader is None:
            raise RuntimeError("drive_leader() needs leader_mode='agent'")
        progress = self.agent_leader.advance(speed, steering)
        self._write_step(int(self.estimate_index[0]), self.agent_leader.step)
        return progress

    def _write_step(self, row: int, k: int) -> None:
        """Copy step ``k`` of bank row ``row``'s estimate and true track into the bank: the
        fields of :func:`_bank_row` at one step, written value by value (a step's hot path;
        tests/test_agent_leader.py checks the bank against ``_bank_row`` of the episode)."""
        estimate, bank, at = self.estimates[row], self.estimate_bank, (row, k)
        heading = float(estimate.heading[k])
        nees = float(estimate.nees[k])
        for name in ("position", "velocity", "acceleration", "pose_covariance"):
            bank[name][at] = getattr(estimate, name)[k]
        bank["heading"][at], bank["nees"][at] = heading, estimate.nees[k]
        bank["position_error"][at], bank["map_size"][at] = (estimate.position_error[k],
                                                            estimate.map_size[k])
        bank["reported"][at] = (estimate.position_error[k], 0.0 if math.isnan(nees) else nees,
                                estimate.map_size[k])
        bank["heading_cs"][at] = math.cos(heading), math.sin(heading)
        track = self.tracks[row]
        self._true_position[at], self._true_heading[at] = track.position[k], track.heading[k]

    # ------------------------------------------------------------------ step
    def leader_view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leader estimate's position, velocity, acceleration at each env's step (B, 2)
        (re-timed at its clock for a reactive leader)."""
        sample = self.leader_sample()
        return sample.position, sample.velocity, sample.acceleration

    def step(self, torques: np.ndarray, advance: np.ndarray | None = None) -> StepResult:
        """Advance every env (or those where ``advance`` (B,) is True; the others are only
        evaluated) by one control period with wheel torques (B, N, 2) [N m].

        Finite torques are clipped to ``[-tau_max, tau_max]`` (counted in the
        ``clipped_torques`` column) and held over ``control_substeps`` RK4 steps of
        ``physics_dt`` (zero-order hold). A NaN/inf torque of an advancing env raises
        :class:`NonFiniteTorqueError` before anything changes.
        """
        torques = self._torque_array(torques)
        if advance is None:
            modes = self._advance_all
        else:
            advance = np.asarray(advance, dtype=bool)
            modes = np.where(advance, kernel.ADVANCE, kernel.EVALUATE).astype(np.int8)
            torques = np.where(advance[:, None, None], torques, 0.0)   # no torque applied
        result = self._run(torques, modes, None)
        self.events_due = self._last_due
        if self.events_due:
            self._apply_events(torques, result)
        return result

    def _apply_events(self, torques: np.ndarray, result: StepResult) -> None:
        """Apply the fleet events due at the envs' new steps (the kernel counted the envs
        that reached their next event) and evaluate those envs again into ``result`` (their
        observations, rewards and ends then reflect the events)."""
        due = self.manager.due()
        for index in due:       # event steps only, never every step
            self.manager.apply(index, self._leader_pose(index))
        modes = np.full(self.num_envs, kernel.SKIP, dtype=np.int8)
        modes[due] = kernel.EVALUATE
        self._run(torques, modes, result)

    def observe(self) -> StepResult:
        """Observations and metrics of the current state (no reward is earned: zero torques)."""
        return self._run(self._zero_torques, self._evaluate_all, None)

    def evaluate(self, torques: np.ndarray) -> StepResult:
        """Observations, rewards (for the torques just applied), episode ends and metrics of
        the current state, without advancing."""
        return self._run(self._torque_array(torques), self._evaluate_all, None)

    def refresh(self, result: StepResult, envs: np.ndarray) -> None:
        """Re-evaluate the envs where ``envs`` (B,) is True (e.g. just reset) into ``result``
        in place, as :meth:`observe` would; the other rows stay as they are."""
        modes = np.where(envs, kernel.EVALUATE, kernel.SKIP).astype(np.int8)
        self._run(self._zero_torques, modes, result)

    def _torque_array(self, torques: np.ndarray) -> np.ndarray:
        torques = np.ascontiguousarray(torques, dtype=np.float64)
        if torques.shape != (self.num_envs, self.n, 2):
            raise ValueError(f"torques must have shape (num_envs, n_followers, 2) = "
                             f"({self.num_envs}, {self.n}, 2), got {torques.shape}")
        return torques

    def _run(self, torques: np.ndarray, modes: np.ndarray, result: StepResult | None
             ) -> StepResult:
        b, n = self.num_envs, self.n
        if result is None:
            result = StepResult(np.empty((b, n, self.layout.size), dtype=np.float32),
                                np.empty((b, n, len(TABLE_COLUMNS))),
                                np.empty((2, b), dtype=bool))
        self.world.update(self.step_index)     # the movers now, held over the step
        if self._numpy_step is not None:
            code, first, second, third = self._numpy_step(
                self.state, self.world.discs, self._plant_arrays, self.bank, torques, modes,
                kernel.Outputs(result.observations, result.table, result.ends))
        else:
            code, first, second, third = self._run_kernel(
                *self._kernel_inputs, torques, modes, result.observations, result.table,
                result.ends, numba.get_num_threads() if self._parallel else 1)
        if code != kernel.OK:
            self._raise(code, first, second, third, torques)
        self._last_due = third
        return result

    def _raise(self, code: int, first: int, second: int, third: int,
               torques: np.ndarray) -> None:
        if code == kernel.NONFINITE_TORQUE:
            raise NonFiniteTorqueError(first, second, third, torques[first, second, third])
        if code == kernel.PAST_EPISODE_DATA:
            raise RuntimeError(f"env {first} is at step {second}, the end of its leader data "
                               f"({self.step_limit} steps); reset it before stepping")
        if code == kernel.BAD_ESTIMATE_INDEX:
            raise ValueError(f"estimate_index of env {first} is {second}, outside the bank of "
                             f"{len(self.estimates)} leader estimates")
        env, robot = np.argwhere(~np.isfinite(self.follower_states).all(axis=-1))[0]
        raise FloatingPointError(
            f"physics diverged in env {env}, follower_{robot}: non-finite state "
            f"{self.follower_states[env, robot]}")

    def known_obstacles(self, k: int = 8, max_range: float = 3.0
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The obstacle map as a follower that knows it and its own position sees it
        (``obstacle_knowledge="map"`` of the reference controllers, docs/obstacles.md):
        world-frame offsets (B, N, k, 2) [m] from each follower to the nearest surface points
        of its ``k`` nearest discs within ``max_range`` [m], and their mask (B, N, k)
        (:func:`fleet_env.world.geometry.nearest_obstacle_points`; the format of the
        ``"nearest"`` sensor)."""
        return nearest_obstacle_points(self.follower_states[..., :2], self.world.discs, k,
                                       max_range)

    def global_state(self) -> np.ndarray:
        """Global state (B, 6N + 12) for centralized critics, see ``FleetParallelEnv.state``."""
        sample = self.leader_sample()
        position, velocity, acceleration = sample.position, sample.velocity, sample.acceleration
        s = self.follower_states
        true_position = sample.true_position
        heading = (np.arctan2(sample.heading[:, 1], sample.heading[:, 0]) if self.config.reactive
                   else self.estimate_bank["heading"][self.estimate_index, self.step_index])
        followers = np.concatenate((s[..., :2] - position[:, None, :], np.cos(s[..., 2:3]),
                                    np.sin(s[..., 2:3]), s[..., 3:5]), axis=-1)
        fraction = (self.step_index / self.n_steps)[:, None]
        leader = np.concatenate((true_position - position, np.cos(heading)[:, None],
                                 np.sin(heading)[:, None], velocity, acceleration,
                                 np.full((self.num_envs, 1), self.radius),
                                 np.full((self.num_envs, 1), self.config.formation_side),
                                 np.full((self.num_envs, 1), self.n_steps * self.config.control_dt),
                                 fraction), axis=-1)
        return np.concatenate((followers.reshape(self.num_envs, -1), leader), axis=-1)

    @property
    def state_size(self) -> int:
        return 6 * self.n + 12


def _kernel_params(config: FleetConfig, radius: float, n_steps: int,
                   layout: ObservationLayout, step_limit: int = -1) -> kernel.KernelParams:
    """The kernel's parameters for ``config`` (r = ``radius``, truncation at ``n_steps``,
    observation offsets and bounds of ``layout``, a reactive episode's ``step_limit``)."""
    unknown = config.dynamics == "unknown"
    noise = config.plant.disturbance_noise_std if unknown else (0.0, 0.0)
    robot = config.robot
    fleet = config.fleet
    # [cos, sin](2 pi k / n) of the shape fit (SPEC §7.3), as numpy evaluates exp(-i 2 pi k/n)
    n = config.n_followers
    phases = np.exp(-2j * np.pi * np.arange(n) / n)
    rotations = np.stack((phases.real, -phases.imag), axis=-1).reshape(-1)
    low, high = layout.bounds()
    return kernel.KernelParams(
        physics_dt=config.physics_dt, control_dt=config.control_dt,
        substeps=config.control_substeps, offset=robot.offset,
        wheel_radius=robot.wheel_radius, half_axle=robot.half_axle,
        coulomb_smoothing=config.plant.coulomb_smoothing, torque_limit=robot.torque_limit,
        noise_std_v=noise[0], noise_std_w=noise[1], plant_active=unknown,
        radius=radius, side=config.formation_side, center_gain=config.center_gain,
        agent_gain=config.agent_gain, potential_weight=config.potential_weight,
        effort_weight=config.effort_weight, collision_distance=config.collision_distance,
        collision_penalty=config.collision_penalty,
        contact=config.world.solid, body_radius=config.body_radius,
        contact_stiffness=config.world.contact_stiffness,
        contact_damping=config.world.contact_damping, contact_margin=CONTACT_MARGIN,
        sensor=SENSORS.index(config.world.follower_sensor),
        at_sensor=layout.sensor_block.start if layout.sensor != "none" else -1,
        lidar_beams=config.world.lidar_beams, lidar_range=config.world.lidar_range,
        nearest_obstacles=config.world.nearest_obstacles,
        n_steps=n_steps, terminate_on_collision=config.terminate_on_collision,
        runaway_speed=config.runaway_speed,
        fleet=config.fleet_management, link_delay=fleet.delay_steps(config.control_dt),
        link_period=fleet.period_steps(config.control_dt), link_dropout=fleet.broadcast_dropout,
        link_perfect=fleet.perfect_link, neighbor_noise=fleet.neighbor_noise,
        at_slot=layout.slot.start if layout.slots else -1,
        at_age=layout.broadcast_age if layout.link else -1,
        sensing_range=config.sensing_range, n_neighbors=layout.n_neighbors,
        at_relative_position=layout.relative_position.start,
        at_heading=layout.heading.start, at_body_velocity=layout.body_velocity.start,
        at_leader_velocity=layout.leader_velocity.start,
        at_leader_acceleration=layout.leader_acceleration.start,
        at_neighbors=layout.neighbors.start, at_neighbor_mask=layout.neighbor_mask.start,
        at_circumradius=layout.circumradius, at_side=layout.side_index,
        n_followers=n, obs_size=layout.size, reactive=config.reactive,
        resume_error=config.reactive_resume_error, stop_error=config.reactive_stop_error,
        rate_step=config.reactive_rate_step, step_limit=step_limit if config.reactive else -1,
        rotations=rotations, low=low, high=high)


_BANK_FIELDS = ("position", "heading", "velocity", "acceleration", "position_error", "nees",
                "map_size", "pose_covariance")


def _reported(estimate: LeaderEstimate) -> np.ndarray:
    """(T+1, 3) [position_error, NEES (0 without SLAM), map_size]: the LEADER_REPORT_KEYS
    columns the kernel copies into every follower's table row."""
    return np.stack((estimate.position_error, np.nan_to_num(estimate.nees, nan=0.0),
                     estimate.map_size), axis=-1)


def _bank_row(estimate: LeaderEstimate) -> dict[str, np.ndarray]:
    """The bank fields of an estimate, every step (one bank row)."""
    row = {name: getattr(estimate, name) for name in _BANK_FIELDS}
    row["reported"] = _reported(estimate)
    row["heading_cs"] = np.stack((np.cos(estimate.heading), np.sin(estimate.heading)), axis=-1)
    return row


def _stack_estimates(estimates: list[LeaderEstimate]) -> dict[str, np.ndarray]:
    rows = [_bank_row(e) for e in estimates]
    return {name: np.ascontiguousarray(np.stack([r[name] for r in rows]), dtype=np.float64)
            for name in rows[0]}

