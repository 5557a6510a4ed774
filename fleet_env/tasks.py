"""What the learner sees: observations, rewards and per-agent metrics (pure, batched).

Observation of follower i (float32, world frame, all relative to the leader *estimate*):

============  =====================  ==================================================
index          name                   meaning [unit]
============  =====================  ==================================================
0:2            relative_position      p_i - x_c_hat [m]
2:4            heading                cos theta_i, sin theta_i
4:6            body_velocity          v_i [m/s], omega_i [rad/s]
6:8            leader_velocity        x_c_hat_dot [m/s]
8:10           leader_acceleration    x_c_hat_ddot [m/s^2]
10:10+2k       neighbors              p_j - p_i of the k nearest followers within S_r,
                                      nearest first, zero where masked [m]
10+2k:10+3k    neighbor_mask          1 where the neighbour slot is valid, else 0
10+3k          circumradius           r [m] (with fleet events: of the live followers' polygon)
11+3k          side                   L [m]
12+3k:15+3k    slot                   only with slot formations (``ObservationLayout.slots``):
                                      [active, s_x, s_y]: 1 while the target is a slot shape
                                      (0 for the polygon, then s = 0), and the assigned slot
                                      ``s_i - x_c_hat`` [m] (world frame)
then           broadcast_age          only with an imperfect leader link
                                      (``ObservationLayout.link``): age of the leader
                                      message the follower holds [s]
end            lidar                  only with ``follower_sensor="lidar"`` (the last
                                      block, ``ObservationLayout.sensor``): ``lidar_beams``
                                      ranges / ``lidar_range`` in [0, 1] (1: nothing in
                                      range), beam j at body-frame angle 2 pi j / beams,
                                      the other followers' bodies seen (docs/obstacles.md)
end            obstacles              only with ``follower_sensor="nearest"`` (the last
                                      blocks): offsets (world frame) to the nearest surface
                                      points of the ``nearest_obstacles`` nearest obstacles
                                      within ``lidar_range``, nearest first, zero where
                                      masked [m]
end            obstacle_mask          1 where the obstacle slot is valid, else 0

Observations are clipped to :meth:`ObservationLayout.bounds`.
============  =====================  ==================================================

Per-agent scalars of a step (the metrics of SPEC §7.3, the reward terms and the reward) form
one table ``(..., N, len(TABLE_COLUMNS))`` float64 whose columns are :data:`TABLE_COLUMNS`;
the views turn its rows into ``infos`` without touching the values.

The functions here are the pure-numpy *reference*; the batched core runs the fused compiled
kernel :mod:`fleet_env.kernel`, which the tests check against these functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.config import MAX_EPISODE_STEPS, FleetConfig
from fleet_env.formation import potential_shares
from fleet_env.geometry import pairwise_deltas
from fleet_env.world.geometry import lidar_ranges, nearest_obstacle_points
from fleet_env.world.layouts import max_obstacle_radius

#: Per-agent metrics of SPEC §7.3 (reported in ``infos`` at reset and after every step), then
#: fleet management's (docs/fleet_management.md): ``formation_error`` [m] (distance to the
#: assigned slot; for the polygon its shape error), ``live_followers`` (the env's count) and
#: ``broadcast_age`` [s] (age of the leader message the follower holds; 0 with a perfect link);
#: then the obstacles' (docs/obstacles.md): ``obstacle_collisions`` (obstacles the follower's
#: body touches after the step) and ``min_obstacle_distance`` [m] (its smallest clearance to
#: an obstacle, negative = penetration depth; 1000 m in an empty world).
METRIC_KEYS = ("radius_error", "spacing_error", "shape_error", "min_pair_distance",
               "leader_estimate_error", "leader_nees", "map_size", "kinetic_energy",
               "potential_energy", "formation_error", "live_followers", "broadcast_age",
               "obstacle_collisions", "min_obstacle_distance")
#: What the leader estimate reports per step, in the columns of METRIC_KEYS (the simulator's
#: truth: the estimate's error, its pose NEES (0 with truth localization) and the map size).
LEADER_REPORT_KEYS = ("leader_estimate_error", "leader_nees", "map_size")
#: Reward terms and action bookkeeping (reported in ``infos`` after a step).
REWARD_KEYS = ("reward_potential", "reward_effort", "reward_collision", "collisions",
               "clipped_torques")
#: Columns of a step's per-agent table: ``infos`` keys in order, then the total reward.
TABLE_COLUMNS = METRIC_KEYS + REWARD_KEYS + ("reward",)


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices and Box bounds of a follower observation (see the module docstring).

    Positions are bounded by ``position_limit`` [m]; velocities, yaw rates and accelerations
    by ``rate_limit``; neighbour offsets by ``sensing_range``; lidar ranges by [0, 1];
    obstacle offsets by ``lidar_range + obstacle_radius`` (no more than ``position_limit``).
    Observations are clipped to these bounds (it only bites for robots that ran away or spin
    fast).

    The obstacle sensor (``sensor``: ``"none"``, ``"lidar"`` or ``"nearest"``, the config's
    ``follower_sensor``) is the last block, so the other indices do not depend on it;
    ``obstacle_radius`` is the largest obstacle radius [m] and ``body_radius`` the radius of
    the other followers' body discs the lidar sees [m].
    """

    n_neighbors: int
    position_limit: float = 100.0
    rate_limit: float = 20.0
    sensing_range: float = 3.0
    radius: float = 1.0
    side: float = 1.5
    slots: bool = False
    link: bool = False
    age_limit: float = 3600.0
    sensor: str = "none"
    lidar_beams: int = 16
    lidar_range: float = 3.0
    nearest_obstacles: int = 4
    obstacle_radius: float = 0.0
    body_radius: float = 0.25

    relative_position = slice(0, 2)
    heading = slice(2, 4)
    body_velocity = slice(4, 6)
    leader_velocity = slice(6, 8)
    leader_acceleration = slice(8, 10)

    @property
    def neighbors(self) -> slice:
        return slice(10, 10 + 2 * self.n_neighbors)

    @property
    def neighbor_mask(self) -> slice:
        return slice(10 + 2 * self.n_neighbors, 10 + 3 * self.n_neighbors)

    @property
    def circumradius(self) -> int:
        return 10 + 3 * self.n_neighbors

    @property
    def side_index(self) -> int:
        return 11 + 3 * self.n_neighbors

    @property
    def slot(self) -> slice:
        """[active, s_x, s_y] (empty without ``slots``)."""
        start = 12 + 3 * self.n_neighbors
        return slice(start, start + 3 * self.slots)

    @property
    def broadcast_age(self) -> int:
        """Index of the message age (only meaningful with ``link``)."""
        return self.slot.stop

    @property
    def sensor_size(self) -> int:
        """Entries of the obstacle sensor block (0 without a sensor)."""
        if self.sensor == "lidar":
            return self.lidar_beams
        if self.sensor == "nearest":
            return 3 * self.nearest_obstacles
        return 0

    @property
    def sensor_block(self) -> slice:
        """The whole obstacle sensor block (empty without a sensor), at the end."""
        start = self.slot.stop + int(self.link)
        return slice(start, start + self.sensor_size)

    @property
    def lidar(self) -> slice:
        """The normalised lidar ranges (empty unless ``sensor == "lidar"``)."""
        block = self.sensor_block
        return block if self.sensor == "lidar" else slice(block.start, block.start)

    @property
    def obstacles(self) -> slice:
        """Offsets to the nearest obstacle surface points, x y per slot (empty unless
        ``sensor == "nearest"``)."""
        start = self.sensor_block.start
        return slice(start, start + 2 * self.nearest_obstacles * (self.sensor == "nearest"))

    @property
    def obstacle_mask(self) -> slice:
        """1 where an obstacle slot is valid (empty unless ``sensor == "nearest"``)."""
        start = self.obstacles.stop
        return slice(start, start + self.nearest_obstacles * (self.sensor == "nearest"))

    @property
    def obstacle_limit(self) -> float:
        """Bound of an obstacle offset component [m]."""
        return min(self.lidar_range + self.obstacle_radius, self.position_limit)

    @property
    def size(self) -> int:
        return self.sensor_block.stop

    def fields(self) -> tuple[tuple[str, slice], ...]:
        """The blocks present in this layout, in index order, as ``(name, slice)``; the names
        are those of the module docstring's table (the env cards list these rows)."""
        blocks = [("relative_position", self.relative_position), ("heading", self.heading),
                  ("body_velocity", self.body_velocity), ("leader_velocity", self.leader_velocity),
                  ("leader_acceleration", self.leader_acceleration),
                  ("neighbors", self.neighbors), ("neighbor_mask", self.neighbor_mask),
                  ("circumradius", slice(self.circumradius, self.circumradius + 1)),
                  ("side", slice(self.side_index, self.side_index + 1))]
        if self.slots:
            blocks.append(("slot", self.slot))
        if self.link:
            blocks.append(("broadcast_age", slice(self.broadcast_age, self.broadcast_age + 1)))
        if self.sensor == "lidar":
            blocks.append(("lidar", self.lidar))
        if self.sensor == "nearest":
            blocks += [("obstacles", self.obstacles), ("obstacle_mask", self.obstacle_mask)]
        return tuple(blocks)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds (low, high) as float32 arrays."""
        high = np.empty(self.size, dtype=np.float32)
        high[self.relative_position] = self.position_limit
        high[self.heading] = 1.0
        high[4:10] = self.rate_limit
        high[self.neighbors] = self.sensing_range
        high[self.neighbor_mask] = 1.0
        high[self.circumradius] = high[self.side_index] = self.position_limit
        high[self.slot] = self.position_limit
        if self.slots:
            high[self.slot.start] = 1.0
        if self.link:
            high[self.broadcast_age] = self.age_limit
        high[self.lidar] = 1.0
        high[self.obstacles] = self.obstacle_limit
        high[self.obstacle_mask] = 1.0
        low = -high
        low[self.lidar] = low[self.obstacle_mask] = 0.0
        low[self.neighbor_mask] = low[self.circumradius] = low[self.side_index] = 0.0
        if self.slots:
            low[self.slot.start] = 0.0
        if self.link:
            low[self.broadcast_age] = 0.0
        return low, high

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split observations shaped (..., size) into named float64 arrays."""
        obs = np.asarray(obs, dtype=np.float64)
        k = self.n_neighbors
        return {
            "relative_position": obs[..., self.relative_position],
            "heading": np.arctan2(obs[..., 3], obs[..., 2]),
            "body_velocity": obs[..., self.body_velocity],
            "leader_velocity": obs[..., self.leader_velocity],
            "leader_acceleration": obs[..., self.leader_acceleration],
            "neighbors": obs[..., self.neighbors].reshape(obs.shape[:-1] + (k, 2)),
            "neighbor_mask": obs[..., self.neighbor_mask] > 0.5,
            "circumradius": obs[..., self.circumradius],
            "side": obs[..., self.side_index],
            **self._fleet_fields(obs),
        }

    def _fleet_fields(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The optional blocks: ``slot_active`` (bool), ``slot`` (..., 2), ``broadcast_age``."""
        fields = {}
        if self.slots:
            fields["slot_active"] = obs[..., self.slot.start] > 0.5
            fields["slot"] = obs[..., self.slot.start + 1:self.slot.stop]
        if self.link:
            fields["broadcast_age"] = obs[..., self.broadcast_age]
        if self.sensor == "lidar":
            fields["lidar"] = obs[..., self.lidar]
        if self.sensor == "nearest":
            fields["obstacles"] = obs[..., self.obstacles].reshape(
                obs.shape[:-1] + (self.nearest_obstacles, 2))
            fields["obstacle_mask"] = obs[..., self.obstacle_mask] > 0.5
        return fields


def observation_layout(config: FleetConfig) -> ObservationLayout:
    """The observation layout of ``config``: with the slot block for slot formations, the
    message age for an imperfect leader link (bounded by the longest episode a config may
    describe, ``MAX_EPISODE_STEPS`` steps) and the follower's obstacle sensor of
    ``config.world`` (its body radius: ``body_radius``, else half ``collision_distance``)."""
    fleet = config.fleet
    world = config.world
    body = world.body_radius if world.body_radius is not None else config.collision_distance / 2
    return ObservationLayout(config.n_neighbors, config.observation_position_limit,
                             config.observation_rate_limit, config.sensing_range,
                             config.circumradius, config.formation_side,
                             slots=fleet.uses_slots, link=not fleet.perfect_link,
                             age_limit=MAX_EPISODE_STEPS * config.control_dt,
                             sensor=world.follower_sensor, lidar_beams=world.lidar_beams,
                             lidar_range=world.lidar_range,
                             nearest_obstacles=world.nearest_obstacles,
                             obstacle_radius=max_obstacle_radius(world), body_radius=body)


def pair_geometry(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets ``p_j - p_i`` (..., N, N, 2) and distances (..., N, N) with an infinite
    diagonal, computed once per step and shared by observations, rewards and metrics."""
    n = p.shape[-2]
    offsets = -pairwise_deltas(p)                     # [..., i, j] = p_j - p_i
    dist = np.sqrt(np.einsum("...k,...k->...", offsets, offsets))
    dist[..., np.arange(n), np.arange(n)] = np.inf
    return offsets, dist


def nearest_neighbors(offsets: np.ndarray, dist: np.ndarray, k: int, sensing_range: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest other followers within range (from :func:`pair_geometry`): offsets
    ``p_j - p_i`` (..., N, k, 2) and a validity mask (..., N, k); slots beyond the N - 1
    other followers or out of range are masked and zero. Equal distances are ordered by
    follower index (a stable sort), so symmetric formations give a deterministic order."""
    n = dist.shape[-1]
    m = min(k, n - 1)
    nearest = np.argsort(dist, axis=-1, kind="stable")[..., :m]
    near_dist = np.take_along_axis(dist, nearest, axis=-1)
    near = np.take_along_axis(offsets, nearest[..., None], axis=-2)
    mask = near_dist <= sensing_range
    near = np.where(mask[..., None], near, 0.0)
    if m < k:
        pad = k - m
        near = np.concatenate((near, np.zeros(near.shape[:-2] + (pad, 2))), axis=-2)
        mask = np.concatenate((mask, np.zeros(mask.shape[:-1] + (pad,), dtype=bool)), axis=-1)
    return near, mask


def build_observations(layout: ObservationLayout, follower_states: np.ndarray,
                       pairs: tuple[np.ndarray, np.ndarray], leader_position: np.ndarray,
                       leader_velocity: np.ndarray, leader_acceleration: np.ndarray,
                       bounds: tuple[np.ndarray, np.ndarray], discs: np.ndarray | None = None
                       ) -> np.ndarray:
    """Observations (..., N, size) float32 from follower states (..., N, 5), their
    :func:`pair_geometry` and the leader estimate (..., 2) (position, velocity, acceleration),
    clipped to ``bounds`` (from :meth:`ObservationLayout.bounds`). With a sensor in the
    layout, ``discs`` (..., M, 3) are the obstacles where they are now (padding rows
    included; None: no obstacle) and the sensor block is written by :func:`write_sensor`."""
    p = follower_states[..., :2]
    theta = follower_states[..., 2]
    shape = p.shape[:-1]
    obs = np.empty(shape + (layout.size,), dtype=np.float32)
    obs[..., layout.relative_position] = p - leader_position[..., None, :]
    obs[..., 2] = np.cos(theta)
    obs[..., 3] = np.sin(theta)
    obs[..., layout.body_velocity] = follower_states[..., 3:5]
    obs[..., layout.leader_velocity] = leader_velocity[..., None, :]
    obs[..., layout.leader_acceleration] = leader_acceleration[..., None, :]
    offsets, mask = nearest_neighbors(*pairs, layout.n_neighbors, layout.sensing_range)
    obs[..., layout.neighbors] = offsets.reshape(shape + (2 * layout.n_neighbors,))
    obs[..., layout.neighbor_mask] = mask
    obs[..., layout.circumradius] = layout.radius
    obs[..., layout.side_index] = layout.side
    if layout.sensor != "none":
        write_sensor(layout, obs, follower_states, pairs[1], discs)
    return np.clip(obs, *bounds, out=obs)


def write_sensor(layout: ObservationLayout, obs: np.ndarray, follower_states: np.ndarray,
                 pair_distances: np.ndarray, discs: np.ndarray | None) -> None:
    """The obstacle sensor block of ``obs`` (..., N, size) in place (unclipped), from the
    follower states (..., N, 5), the pair distances (..., N, N) of :func:`pair_geometry`
    (infinite for robots that are not in the world, who the lidar does not see) and the
    discs (..., M, 3) (docs/obstacles.md): the lidar's ranges / ``lidar_range``
    (:func:`fleet_env.world.geometry.lidar_ranges`, the other followers' bodies included),
    or the nearest obstacles' offsets and mask
    (:func:`fleet_env.world.geometry.nearest_obstacle_points`, obstacles only)."""
    p = follower_states[..., :2]
    if discs is None:
        discs = np.zeros(p.shape[:-2] + (0, 3))
    if layout.sensor == "lidar":
        ranges = lidar_ranges(p, follower_states[..., 2], layout.lidar_beams, discs,
                              layout.lidar_range, robots=True, robot_radius=layout.body_radius,
                              visible=np.isfinite(pair_distances))
        obs[..., layout.lidar] = ranges / layout.lidar_range
    elif layout.sensor == "nearest":
        offsets, mask = nearest_obstacle_points(p, discs, layout.nearest_obstacles,
                                                layout.lidar_range)
        obs[..., layout.obstacles] = offsets.reshape(p.shape[:-1] + (-1,))
        obs[..., layout.obstacle_mask] = mask


@dataclass(frozen=True)
class RewardTerms:
    """Per-follower reward decomposition (..., N); ``total`` is their sum."""

    potential: np.ndarray      # -potential_weight * (share of U)
    effort: np.ndarray         # -effort_weight * ||tau||^2
    collision: np.ndarray      # -collision_penalty * (collisions + obstacle collisions)
    collisions: np.ndarray     # number of followers or leader closer than collision_distance
    potential_energy: np.ndarray  # the share of U itself [J]

    @property
    def total(self) -> np.ndarray:
        return self.potential + self.effort + self.collision


def compute_rewards(p: np.ndarray, pair_distances: np.ndarray, leader_true: np.ndarray,
                    leader_estimate: np.ndarray, tau: np.ndarray, *, radius: float, side: float,
                    center_gain: float, agent_gain: float, potential_weight: float,
                    effort_weight: float, collision_distance: float,
                    collision_penalty: float,
                    obstacle_collisions: np.ndarray | float = 0.0) -> RewardTerms:
    """Per-follower reward: minus its share of the formation potential U around the leader
    *estimate*, minus control effort ``||tau||^2``, minus a penalty per collision (another
    follower or the true leader closer than ``collision_distance``, or an obstacle its body
    touches: ``obstacle_collisions``, docs/obstacles.md)."""
    share = potential_shares(p, leader_estimate, radius, side, center_gain, agent_gain)
    to_leader = np.linalg.norm(p - leader_true[..., None, :], axis=-1)
    collisions = (pair_distances < collision_distance).sum(axis=-1) + (to_leader < collision_distance)
    return RewardTerms(
        potential=-potential_weight * share,
        effort=-effort_weight * np.einsum("...k,...k->...", tau, tau),
        collision=-collision_penalty * (collisions + obstacle_collisions),
        collisions=collisions,
        potential_energy=share,
    )
