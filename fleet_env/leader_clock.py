"""The reactive leader's clock: the planned leader motion re-timed by a rate law (numpy).

``leader_mode="reactive"`` (docs/reactive_leader.md) drives the scripted leader's planned motion
at a variable speed. Each env holds a leader clock ``c`` [env steps along the leader bank's
rows] and a rate ``r`` in [0, 1]; the leader is read at ``c`` instead of at the env's step. This
module is the numpy reference of the re-timing and of the rate law; the compiled kernel
(:mod:`fleet_env.kernel`) has its own twin, and the tests compare the two.

Clock state per env, ``KernelState.leader_clock`` (B, CLOCK_SIZE) float64, columns
:data:`CLOCK`, :data:`RATE`, :data:`RATE_CHANGE` (``r_k - r_{k-1}``), :data:`ERROR` (the
formation error of the last evaluation [m]) and :data:`STOPPED` (1.0 while latched stopped).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["CLOCK", "CLOCK_SIZE", "ERROR", "RATE", "RATE_CHANGE", "STOPPED", "LeaderSample",
           "advance_clock", "rate_target", "reactive_steps", "retimed_sample", "scripted_sample",
           "start_clock", "true_rows"]

CLOCK, RATE, RATE_CHANGE, ERROR, STOPPED = range(5)
CLOCK_SIZE = 5


class LeaderSample(NamedTuple):
    """What an evaluation reads of the leader, per env (R rows)."""

    position: np.ndarray       # (R, 2) x_c_hat [m]
    velocity: np.ndarray       # (R, 2) x_c_hat_dot [m/s]
    acceleration: np.ndarray   # (R, 2) x_c_hat_ddot [m/s^2]
    reported: np.ndarray       # (R, 3) tasks.LEADER_REPORT_KEYS
    heading: np.ndarray        # (R, 2) cos, sin of the estimate's heading
    true_position: np.ndarray  # (R, 2) the true leader [m]


def start_clock() -> np.ndarray:
    """An episode's first clock row: clock 0, rate 1 (the scripted pace), nothing latched."""
    row = np.zeros(CLOCK_SIZE)
    row[RATE] = 1.0
    return row


def reactive_steps(track_steps: int, time_limit: float) -> int:
    """The reactive episode's length [env steps]: ``ceil(time_limit x track_steps)``."""
    return int(math.ceil(time_limit * track_steps - 1e-9))


def true_rows(bank, rows: np.ndarray) -> np.ndarray:
    """The rows of ``bank.true_position`` (K or 1, T+1, 2) that bank rows ``rows`` read: their
    own true tracks, or the one shared track."""
    return rows if bank.true_position.shape[0] > 1 else np.zeros_like(rows)


def scripted_sample(bank, rows: np.ndarray, steps: np.ndarray) -> LeaderSample:
    """The bank (a :class:`fleet_env.kernel.LeaderBank`) at rows ``rows``, steps ``steps``."""
    return LeaderSample(bank.position[rows, steps], bank.velocity[rows, steps],
                        bank.acceleration[rows, steps], bank.reported[rows, steps],
                        bank.heading[rows, steps], bank.true_position[true_rows(bank, rows),
                                                                      steps])


def retimed_sample(bank, rows: np.ndarray, clock: np.ndarray, control_dt: float
                   ) -> LeaderSample:
    """The leader of bank rows ``rows`` re-timed by ``clock`` (R, CLOCK_SIZE).

    With the planned time ``tau(t)`` [s] and ``d tau / dt = r`` (the clock ``c = tau /
    control_dt``), the re-timed motion is ``p~(t) = p(tau(t))``; by the chain rule

        p~'(t) = r p'(tau),        p~''(t) = r^2 p''(tau) + r' p'(tau),

    with ``r' = RATE_CHANGE / control_dt``. ``p(tau)`` and every other quantity (heading as
    (cos, sin) renormalised, the SLAM report, the true position) are linear interpolations
    between rows ``floor(c)`` and ``floor(c) + 1`` of the bank (the last row at the
    track's end); ``p'`` and ``p''`` are the bank's
    velocity and acceleration interpolated the same way. At ``r = 1``, ``r' = 0`` and an integer
    clock this is exactly :func:`scripted_sample` at that step.
    """
    last = bank.position.shape[1] - 1
    c = clock[:, CLOCK]
    low = np.minimum(np.floor(c).astype(np.int64), last)
    high = np.minimum(low + 1, last)
    w = (c - low)[:, None]

    def lerp(values: np.ndarray, at: np.ndarray = rows) -> np.ndarray:
        a, b = values[at, low], values[at, high]
        return a + w * (b - a)

    heading = lerp(bank.heading)
    heading = heading / np.sqrt(heading[:, :1] ** 2 + heading[:, 1:] ** 2)
    rate = clock[:, RATE:RATE + 1]
    velocity = lerp(bank.velocity)
    rate_dot = clock[:, RATE_CHANGE:RATE_CHANGE + 1] / control_dt
    acceleration = rate * rate * lerp(bank.acceleration) + rate_dot * velocity
    return LeaderSample(lerp(bank.position), rate * velocity, acceleration,
                        lerp(bank.reported), heading,
                        lerp(bank.true_position, true_rows(bank, rows)))


def rate_target(error: np.ndarray, stopped: np.ndarray, resume_error: float,
                stop_error: float) -> tuple[np.ndarray, np.ndarray]:
    """The rate the leader aims for and the new latch, from the last formation error [m].

    At or above ``stop_error`` the leader latches stopped (target 0) and stays so until the
    error is back at or below ``resume_error`` (hysteresis). Unlatched, the target is 1 at or
    below ``resume_error`` and falls linearly to 0 at ``stop_error``.
    """
    stopped = np.where(error >= stop_error, True, np.where(error <= resume_error, False, stopped))
    band = (stop_error - error) / (stop_error - resume_error)
    target = np.where(stopped, 0.0, np.clip(band, 0.0, 1.0))
    return target, stopped


def advance_clock(clock: np.ndarray, resume_error: float, stop_error: float, rate_step: float,
                  last_row: float) -> None:
    """One env step of the clocks (R, CLOCK_SIZE) in place: the rate moves towards
    :func:`rate_target` by at most ``rate_step`` (a car cannot stop at once), then the clock
    advances by the new rate, clamped at the bank's ``last_row``."""
    target, stopped = rate_target(clock[:, ERROR], clock[:, STOPPED] > 0.0, resume_error,
                                  stop_error)
    change = np.clip(target - clock[:, RATE], -rate_step, rate_step)
    clock[:, RATE] = clock[:, RATE] + change
    clock[:, RATE_CHANGE] = change
    clock[:, STOPPED] = stopped.astype(np.float64)
    clock[:, CLOCK] = np.minimum(clock[:, CLOCK] + clock[:, RATE], last_row)
