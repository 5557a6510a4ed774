"""Ray RLlib beyond one machine: a local 2-node Ray cluster, env runners on both nodes."""

import math
import os
import time

import numpy as np
import pytest

from baselines.training.ray_cluster import (
    SAMPLER_RESOURCE,
    alive_node_ids,
    local_cluster,
    spread_resources,
)
from baselines.training.rllib_ppo import RLlibSettings, runner_resources, train_rllib

try:
    import ray
    import ray.rllib  # noqa: F401
except ImportError:
    ray = None
needs_ray = pytest.mark.skipif(ray is None, reason="needs the 'rllib' extra (ray[rllib])")


def node_pids(cluster) -> list[int]:
    """The pids of every process of every node of a ``ray.cluster_utils.Cluster``."""
    return [info.process.pid for node in cluster.list_all_nodes()
            for infos in node.all_processes.values() for info in infos]


def alive(pids: list[int], timeout: float = 30.0) -> list[int]:
    """The pids still running after waiting up to ``timeout`` s for them to exit."""
    deadline = time.monotonic() + timeout
    while True:
        running = [pid for pid in pids if _running(pid)]
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(0.5)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize(("runners", "nodes", "per_node"), [(1, 2, 1), (2, 2, 1), (3, 2, 2),
                                                            (4, 2, 2), (3, 1, 3), (5, 3, 2)])
def test_spread_resources_let_at_most_a_node_share_of_runners_on_a_node(runners, nodes,
                                                                        per_node):
    share = spread_resources(runners, nodes)[SAMPLER_RESOURCE]
    assert per_node * share <= 1.0 < (per_node + 1) * share      # a node's unit holds per_node
    assert per_node * nodes >= runners                           # and all of them fit


def test_spreading_is_validated():
    with pytest.raises(ValueError, match="num_nodes"):
        spread_resources(2, 0)
    with pytest.raises(ValueError, match="spread_nodes"):
        RLlibSettings(num_env_runners=0, spread_nodes=2)
    assert runner_resources(RLlibSettings(num_env_runners=2)) == {}
    assert runner_resources(RLlibSettings(num_env_runners=2, spread_nodes=2)) == {
        SAMPLER_RESOURCE: 1.0}


@needs_ray
def test_local_cluster_tears_down_after_an_error():
    pids: list[int] = []
    with pytest.raises(KeyError, match="boom"), local_cluster(cpus_per_node=(1, 1)) as cluster:
        pids = node_pids(cluster)
        assert len(alive_node_ids()) == 2
        raise KeyError("boom")
    assert pids and not ray.is_initialized()
    assert alive(pids) == []


@needs_ray
@pytest.mark.slow
def test_one_iteration_with_env_runners_on_two_nodes():
    settings = RLlibSettings(env=(("n_followers", 3), ("max_cycles", 40)), iterations=1,
                             num_env_runners=2, spread_nodes=2, train_batch_size=240,
                             minibatch_size=120, num_epochs=1)
    with local_cluster(cpus_per_node=(2, 2)) as cluster:
        nodes = alive_node_ids()
        pids = node_pids(cluster)
        result = train_rllib(settings, address=cluster.address, verbose=False)
        assert ray.is_initialized()          # the cluster's connection is left to its owner
    assert len(nodes) == 2
    assert len(result.env_runner_nodes) == 2 and sorted(result.env_runner_nodes) == nodes
    assert len(result.returns) == 1 and np.isfinite(result.returns[0])
    assert result.timesteps[0] >= 240 // 3 and math.isfinite(result.seconds[0])
    assert not ray.is_initialized() and alive(pids) == []


class FakeRunnerGroup:
    """An ``EnvRunnerGroup`` of remote runners on given nodes (``foreach`` gets node ids)."""

    def __init__(self, nodes: dict[int, str]):
        self.nodes = nodes

    def healthy_worker_ids(self) -> list[int]:
        return sorted(self.nodes)

    def foreach_env_runner(self, func, *, remote_worker_ids, local_env_runner):
        assert not local_env_runner
        return [self.nodes[i] for i in remote_worker_ids]


def test_the_scaling_benchmark_takes_runners_interleaved_over_nodes_head_first(monkeypatch):
    from benchmarks import rllib_scaling

    monkeypatch.setattr(rllib_scaling, "runner_node_id", lambda runner=None: "head")
    algo = type("Algo", (), {"env_runner_group": FakeRunnerGroup(
        {1: "worker", 2: "worker", 3: "head", 4: "head"})})()
    order = rllib_scaling.runner_ids_spread(algo)
    assert order == [3, 1, 4, 2]           # 1 runner: head; 2: one per node; 4: two per node


def test_the_local_nodes_option_trains_on_a_local_cluster_spread_over_it(monkeypatch):
    from contextlib import contextmanager

    from baselines.training import rllib_ppo

    calls = {}

    @contextmanager
    def fake_cluster(cpus_per_node):
        calls["cpus_per_node"] = list(cpus_per_node)
        yield None

    def fake_train(settings, **kwargs):
        calls["settings"], calls["kwargs"] = settings, kwargs
        return rllib_ppo.RLlibResult(settings)

    monkeypatch.setattr(rllib_ppo, "local_cluster", fake_cluster)
    monkeypatch.setattr(rllib_ppo, "train_rllib", fake_train)
    assert rllib_ppo.main(["--local-nodes", "2", "--num-cpus", "3", "--env-runners", "4"]) == 0
    assert calls["cpus_per_node"] == [3, 3] and "address" not in calls["kwargs"]
    assert calls["settings"].spread_nodes == 2 and calls["settings"].num_env_runners == 4
    with pytest.raises(SystemExit, match="drop --address"):
        rllib_ppo.main(["--local-nodes", "2", "--address", "auto"])
