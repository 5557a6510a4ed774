"""Observation features for learned policies: the follower observation in its own body frame.

The env's observation (:class:`fleet_env.tasks.ObservationLayout`) is in the world frame, but
the formation task is invariant under rotations of the world: what a follower should do
depends only on where the leader, its goal ring and its neighbours are *relative to its own
heading*, because its wheel torques act in its body frame. :func:`to_body_frame` rotates every
world-frame vector of an observation (position relative to the leader estimate, the leader
estimate's velocity and acceleration, the neighbour offsets) by ``-theta``; the heading
``(cos theta, sin theta)``, the body velocities, the neighbour mask, ``r`` and ``L`` are kept.
With the fleet blocks of issue 12 the assigned slot ``s_i - x_c_hat`` is rotated too (its
``active`` flag and the message age are kept); with the obstacle sensor of issue 13 the
nearest obstacles' offsets are rotated (their mask kept), the lidar is in the body frame
already and kept.
The result has the same layout and size, so a network sees the same kind of input, but no
longer has to learn the rotation itself. It uses nothing but the follower's own observation.
"""

from __future__ import annotations

import numpy as np

from fleet_env.tasks import ObservationLayout

FRAMES = ("world", "body")


def to_body_frame(observations: np.ndarray, layout: ObservationLayout) -> np.ndarray:
    """Follower observations (..., D) in the world frame -> the same (..., D) in each
    follower's body frame (float32, a new array)."""
    obs = np.asarray(observations)
    if obs.shape[-1] != layout.size:
        raise ValueError(f"observations must end in the layout size {layout.size}, got shape "
                         f"{obs.shape}")
    out = np.array(obs, dtype=np.float32)
    c = obs[..., layout.heading.start, None].astype(np.float64)
    s = obs[..., layout.heading.start + 1, None].astype(np.float64)
    vectors = [layout.relative_position, layout.leader_velocity, layout.leader_acceleration]
    for k in range(layout.n_neighbors):
        start = layout.neighbors.start + 2 * k
        vectors.append(slice(start, start + 2))
    if layout.slots:   # [active, s_x, s_y]: the slot vector
        vectors.append(slice(layout.slot.start + 1, layout.slot.stop))
    vectors += [slice(start, start + 2)
                for start in range(layout.obstacles.start, layout.obstacles.stop, 2)]
    for part in vectors:
        x = obs[..., part.start, None].astype(np.float64)
        y = obs[..., part.start + 1, None].astype(np.float64)
        # R(theta)^T [x, y]: the components along the body's forward and left axes
        out[..., part] = np.concatenate((c * x + s * y, -s * x + c * y), axis=-1)
    return out


class FeatureMap:
    """A picklable observation transform for a frame name (``"world"``: identity). Takes one
    follower's observations (..., D) or a fleet's concatenated ones (..., N * D).
    ``layout`` is the follower observation's :class:`ObservationLayout`, or its
    ``n_neighbors`` for the default layout (no fleet blocks)."""

    def __init__(self, frame: str, layout: ObservationLayout | int) -> None:
        if frame not in FRAMES:
            raise ValueError(f"observation frame must be one of {FRAMES}, got {frame!r}")
        self.frame = frame
        self.layout = (layout if isinstance(layout, ObservationLayout)
                       else ObservationLayout(layout))

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float32)
        size = self.layout.size
        if obs.shape[-1] % size:
            raise ValueError(f"observations must end in a multiple of {size}, got {obs.shape}")
        if self.frame == "world":
            return obs
        grouped = obs.reshape(obs.shape[:-1] + (obs.shape[-1] // size, size))
        return to_body_frame(grouped, self.layout).reshape(obs.shape)
