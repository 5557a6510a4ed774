"""A VMAS peer of fleet_env for the throughput benchmark: N differential-drive robots keeping a
regular polygon about a leader point, in VMAS's own idiom.

Chosen to be comparable with fleet_env's default task, and kind to VMAS: a 0.05 s step of 5
physics substeps (fleet_env: 5 RK4 substeps of 0.01 s), DiffDrive dynamics with RK4, no contact
physics between robots (fleet_env has none either; it only counts collisions), and the same
once-counted formation potential as the reward (SPEC §3.1). Observations: position relative to
the leader, velocity, heading (cos, sin) and the other robots' relative positions.
Only imported by ``benchmarks/throughput.py`` when ``vmas`` is installed.
"""

from __future__ import annotations

import math

import torch
from vmas.simulator.core import Agent, Landmark, World
from vmas.simulator.dynamics.diff_drive import DiffDrive
from vmas.simulator.scenario import BaseScenario


class FormationScenario(BaseScenario):
    """``n_agents`` DiffDrive robots around a leader landmark at the origin."""

    def make_world(self, batch_dim: int, device: torch.device, **kwargs) -> World:
        self.n_agents = kwargs.pop("n_agents", 5)
        self.side = kwargs.pop("side", 1.5)                    # L [m]
        self.center_gain = kwargs.pop("center_gain", 10.0)     # K_c
        self.agent_gain = kwargs.pop("agent_gain", 30.0)       # K_a
        if kwargs:
            raise TypeError(f"unknown scenario arguments {sorted(kwargs)}")
        self.radius = self.side / (2.0 * math.sin(math.pi / self.n_agents))
        world = World(batch_dim, device, dt=0.05, substeps=5, x_semidim=20.0, y_semidim=20.0)
        for i in range(self.n_agents):
            world.add_agent(Agent(name=f"robot_{i}", collide=False, u_range=[1.0, 2.0],
                                  dynamics=DiffDrive(world, integration="rk4")))
        self.leader = Landmark(name="leader", collide=False)
        world.add_landmark(self.leader)
        return world

    def reset_world_at(self, env_index: int | None = None) -> None:
        shape = (self.world.batch_dim, 2) if env_index is None else (2,)
        for i, agent in enumerate(self.world.agents):
            angle = 2.0 * math.pi * i / self.n_agents + 0.3
            start = torch.tensor([0.5 * math.cos(angle), 0.5 * math.sin(angle)],
                                 device=self.world.device)
            jitter = 0.05 * (torch.rand(shape, device=self.world.device) - 0.5)
            agent.set_pos(start + jitter, batch_index=env_index)
        self.leader.set_pos(torch.zeros(shape, device=self.world.device), batch_index=env_index)

    def _positions(self) -> torch.Tensor:
        return torch.stack([a.state.pos for a in self.world.agents], dim=1)   # (B, N, 2)

    def reward(self, agent: Agent) -> torch.Tensor:
        """Minus the agent's share of U = sum_i V_c + sum_{i<j} V_a (SPEC §3.1)."""
        delta = agent.state.pos - self.leader.state.pos
        d_c = torch.linalg.vector_norm(delta, dim=-1)
        d = torch.linalg.vector_norm(self._positions() - agent.state.pos[:, None], dim=-1)
        gap = torch.clamp(d - self.side, max=0.0)
        gap = torch.where(d > 0, gap, torch.zeros_like(gap))              # itself
        share = (0.5 * self.center_gain * (d_c - self.radius) ** 2
                 + 0.25 * self.agent_gain * (gap ** 2).sum(dim=-1))
        return -share

    def observation(self, agent: Agent) -> torch.Tensor:
        others = self._positions() - agent.state.pos[:, None]
        return torch.cat([agent.state.pos - self.leader.state.pos, agent.state.vel,
                          torch.cos(agent.state.rot), torch.sin(agent.state.rot),
                          others.flatten(start_dim=1)], dim=-1)
