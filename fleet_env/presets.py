"""Named tasks: configuration presets with a Gymnasium id and an env card each.

``fleet_env.parallel_env(task="follower_failure")``, ``fleet_env.env(task=...)``,
``fleet_env.vector_env(task=...)`` and ``gym.make("fleet_env/FollowerFailure-v0")`` build the
preset's config; keyword arguments given alongside override the preset's values. The cards
of docs/tasks.md are :func:`cards_markdown` (a test keeps the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["TASKS", "Task", "cards_markdown", "task_overrides"]


@dataclass(frozen=True)
class Task:
    """A named task: its config overrides (``FleetConfig`` fields), Gymnasium id and card;
    ``history``: the id's version history, one entry per version (bump the id's version when
    the task's dynamics, reward or observations change)."""

    name: str
    env_id: str
    summary: str
    tests: str
    overrides: dict[str, Any] = field(default_factory=dict)
    #: (id version, fleet_env release, what changed), oldest first; bump the id's version
    #: when the task's dynamics, rewards or observations change
    history: tuple[tuple[str, str, str], ...] = (("v0", "0.1.0", "new (issue 12)."),)
    #: registered as a Gymnasium id (centralized env and vector envs); False for a task with
    #: heterogeneous agents (the leader agent), which only the PettingZoo views carry:
    #: ``env_id`` then names its version and is not registered
    gym: bool = True

    def history_entries(self) -> list[str]:
        """The version history, one line per version: ``v0 (fleet_env 0.1.0): new ...``."""
        return [f"{version} (fleet_env {release}): {note}"
                for version, release, note in self.history]

    def card(self) -> str:
        """The env card (markdown): what it tests, its settings and its version history."""
        settings = "\n".join(f"| `{key}` | `{value!r}` |" for key, value in self.overrides.items())
        history = "\n".join(f"* {entry}" for entry in self.history_entries())
        views = "" if self.gym else ", PettingZoo ParallelEnv/AEC only: no Gymnasium id"
        return (f"### `{self.name}` (`{self.env_id}`{views})\n\n{self.summary}\n\n"
                f"**What it tests.** {self.tests}\n\n| setting | value |\n|---|---|\n{settings}\n"
                f"\n**Version history.**\n\n{history}\n")


_CRUISE = dict(n_followers=5, scenario="thesis_s2")
_ISSUE_13 = (("v0", "0.1.0", "new (issue 13)."),)
#: every obstacle task gives the followers the 16-beam lidar, so that sensor-based policies
#: (learned, or the reference controllers with ``obstacle_knowledge="sensor"``) can run
_LIDAR = dict(scenario="thesis_s2", follower_sensor="lidar")


def _obstacle_tasks(n: int) -> tuple[Task, ...]:
    """The obstacle tasks of issue 13 (docs/obstacles.md) at ``n`` followers."""
    fleet = f"{'Three' if n == 3 else 'Five'} followers on S2"
    return (
        Task(f"forest{n}", f"fleet_env/Forest{n}-v0",
             f"{fleet} through a forest: 16 random discs (1.5 per metre of path) (radii "
             "0.1-0.3 m, centres 0.5-2.5 m to either side of the path, none within 0.4 m + "
             "its radius of the leader's path), drawn per episode from the reset seed. Bodies "
             "are solid (spring-damper contact); each follower has a 16-beam lidar.",
             "Formation keeping while avoiding obstacles the formation's polygon sweeps "
             "through: obstacle collisions, minimum clearance and the formation error.",
             {**_LIDAR, "n_followers": n, "obstacles": "forest"}, _ISSUE_13),
        Task(f"corridor{n}", f"fleet_env/Corridor{n}-v0",
             f"{fleet}; over the middle third of the path two walls (chains of 0.15 m discs) "
             "run 1.8 m apart, narrower than the formation with its bodies (for five "
             "followers by about 1 m), so it must narrow to pass and re-form after.",
             "Squeezing a formation through a passage and recovering its shape: collisions, "
             "the deformation inside and the recovery time after.",
             {**_LIDAR, "n_followers": n, "obstacles": "corridor"}, _ISSUE_13),
        Task(f"gate{n}", f"fleet_env/Gate{n}-v0",
             f"{fleet}; at the middle of the path a wall crosses it with a 1.0 m gap centred "
             "on the path, so the followers pass it one at a time.",
             "Passing a gap narrower than the formation (two bodies do not fit side by side): "
             "ordering through the gate without collisions, then re-forming.",
             {**_LIDAR, "n_followers": n, "obstacles": "gate"}, _ISSUE_13),
        Task(f"traffic{n}", f"fleet_env/Traffic{n}-v0",
             f"{fleet} crossed by 5 moving discs (radius 0.25 m, other robots) that go back "
             "and forth at 0.3 m/s on 6 m beats across the path, each at the far end of its "
             "beat when the leader passes its crossing, so they cut through the formation "
             "behind or ahead of it.",
             "Avoiding moving obstacles that do not yield: collisions with movers and the "
             "formation error while dodging.",
             {**_LIDAR, "n_followers": n, "moving_obstacles": 5}, _ISSUE_13),
    )
TASKS: dict[str, Task] = {task.name: task for task in (
    Task("shape_switching", "fleet_env/ShapeSwitching-v0",
         "Five followers on the thesis path S2 start in the thesis polygon, switch to a line "
         "abreast at 60 s and to a wedge at 100 s (slot shapes in the leader's frame, slots "
         "assigned by the Hungarian method at each switch).",
         "Reconfiguration between a rotation-free polygon and heading-fixed slot shapes while "
         "the leader drives and turns: reconfiguration time and collisions after each switch.",
         {**_CRUISE, "formation_schedule": ((60.0, "line"), (100.0, "wedge"))}),
    Task("follower_failure", "fleet_env/FollowerFailure-v0",
         "Five followers hold the polygon on S2; follower_2's drive fails at 60 s, mid-cruise: "
         "it brakes to a stop and stays as an obstacle, and the other four re-form the square.",
         "Re-forming for n - 1 around a stopped robot that must not be hit; in PettingZoo the "
         "failed agent terminates and leaves `env.agents`.",
         {**_CRUISE, "failures": ((60.0, 2),)}),
    Task("follower_arrival", "fleet_env/FollowerArrival-v0",
         "Four followers start in the square on S2; follower_4 arrives at 40 s behind the "
         "formation and the five re-form the pentagon.",
         "Joining a moving formation: the arriving agent enters `env.agents` mid-episode and "
         "the polygon grows from 4 to 5.",
         {**_CRUISE, "arrivals": ((40.0, 4),)}),
    Task("lossy_link", "fleet_env/LossyLink-v0",
         "Five followers hold the polygon on S2 while the leader's broadcast arrives 0.5 s late "
         "and 20 % of the messages are lost; each follower sees the last message it received "
         "and its age.",
         "Formation keeping on stale leader information: the error against the current leader "
         "estimate, and how much a follower gains by extrapolating the message by its age.",
         {**_CRUISE, "broadcast_delay": 0.5, "broadcast_dropout": 0.2}),
    Task("random_paths", "fleet_env/RandomPaths-v0",
         "Three followers hold the thesis triangle around a leader that drives a fresh smooth "
         "random path every episode, drawn from the reset seed (a 10 m random walk of "
         "waypoints 1 m apart turning up to 40 deg, splined, curvature below 0.70 1/m, S2's "
         "hold-ramp-cruise-stop timing, 152.5 s episodes), in a landmark world laid along "
         "the path, with a fresh leader SLAM run per episode. Train here; evaluate on the "
         "thesis paths S1 and S2, which the training never sees (held out: "
         "`parallel_env(scenario=\"thesis_s2\")`).",
         "Generalisation of a formation policy beyond the four fixed leader paths and the "
         "pool of 16 SLAM noise traces: no two training episodes share a path, a world or a "
         "noise trace; the held-out thesis paths measure what was learnt.",
         {"n_followers": 3, "scenario": "random"},
         (("v0", "0.1.0", "new (issue 14)."),)),
    Task("reactive_leader", "fleet_env/ReactiveLeader-v0",
         "Five followers on S2 behind a reactive leader (docs/reactive_leader.md): it drives the "
         "planned S2 motion re-timed, slowing when the largest follower formation error passes "
         "0.25 m, stopping at 0.5 m and waiting until the error is back under 0.25 m; the "
         "episode ends when the leader reaches the end of S2, or after twice the scripted "
         "duration. `infos` report `leader_progress` and `leader_rate`.",
         "A fleet that the leader waits for: the time to finish S2 (the reference controllers "
         "take about the scripted time; zero-torque followers stop the leader at the start) and "
         "the formation error on a leader that starts and stops with the fleet.",
         {**_CRUISE, "leader_mode": "reactive"},
         history=(("v0", "0.1.0", "new (issue 14)."),)),
    Task("learned_leader", "fleet_env/LearnedLeader-v0",
         "Three followers on S2 behind a leader that is an agent (docs/leader.md, \"The "
         "leader as an agent\"): `\"leader\"` joins `possible_agents` (last) and commands its "
         "car's speed in [0, 0.2] m/s and steering in [-35, 35] deg every step; it sees its "
         "own SLAM estimate (pose, velocity), its map size, the followers' largest and mean "
         "formation error and its progress along S2, and is rewarded for progress along S2 "
         "minus 0.02 x the followers' mean formation error [1/m]. Its EKF-SLAM runs online "
         "in the step. PettingZoo ParallelEnv and AEC only (heterogeneous agents: no "
         "Gymnasium id; the fixed-shape views refuse `leader_mode=\"agent\"`).",
         "Learning (or scripting) a leader that drives its path while keeping its fleet "
         "together, jointly with or against the followers' policies: progress along S2 "
         "against the formation error it causes, on the leader's own SLAM estimate.",
         {"n_followers": 3, "scenario": "thesis_s2", "leader_mode": "agent"},
         history=(("v0", "0.1.0", "new (issue 14)."),), gym=False),
    *(task for n in (3, 5) for task in _obstacle_tasks(n)),
)}


def task_overrides(task: str | None) -> dict[str, Any]:
    """The config overrides of task ``task`` (``{}`` for None); ``ValueError`` naming the
    known tasks for another name."""
    if task is None:
        return {}
    if not isinstance(task, str) or task not in TASKS:
        raise ValueError(f"unknown task {task!r}; tasks are {sorted(TASKS)}")
    return dict(TASKS[task].overrides)


def cards_markdown() -> str:
    """Every task's env card, in order (the body of docs/tasks.md)."""
    return "\n".join(task.card() for task in TASKS.values())
