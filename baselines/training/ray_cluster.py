"""A multi-node Ray cluster on one machine, and env runners spread over a cluster's nodes.

``local_cluster(cpus_per_node=(2, 2))`` starts a head node and worker nodes as separate Ray
node processes (``ray.cluster_utils.Cluster``: each node its own raylet and object store, the
head node also the GCS), connects the driver and tears everything down on exit. It is the
cluster a test can start; a real one is started with ``ray start`` (see
``docs/tutorials/ray_cluster.md``).

Spreading: every node offers one unit of the custom resource ``SAMPLER_RESOURCE``, and each
env runner asks for ``1 / ceil(runners / nodes)`` of it (:func:`spread_resources`), so that no
node holds more than its share of the runners. On a real cluster, start each node with
``ray start ... --resources='{"fleet_sampler": 1}'`` for the same effect.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from fleet_env.validation import check_count, check_counts

SAMPLER_RESOURCE = "fleet_sampler"
# Ray's resource quantities are fixed-point with 4 decimals: round a share down to them, so
# that ceil(runners / nodes) shares still fit in one unit.
_RESOURCE_DECIMALS = 4


def spread_resources(num_env_runners: int, num_nodes: int) -> dict[str, float]:
    """The ``custom_resources_per_env_runner`` that spread ``num_env_runners`` runners over
    ``num_nodes`` nodes offering one unit of ``SAMPLER_RESOURCE`` each (at most
    ``ceil(num_env_runners / num_nodes)`` runners per node)."""
    check_count("num_env_runners", num_env_runners, 1)
    check_count("num_nodes", num_nodes, 1)
    per_node = math.ceil(num_env_runners / num_nodes)
    share = math.floor(10 ** _RESOURCE_DECIMALS / per_node) / 10 ** _RESOURCE_DECIMALS
    return {SAMPLER_RESOURCE: share}


def _node_args(num_cpus: int, object_store_mb: int) -> dict[str, Any]:
    return {"num_cpus": num_cpus, "resources": {SAMPLER_RESOURCE: 1.0},
            "object_store_memory": object_store_mb * 1024 ** 2, "include_dashboard": False}


def _head_args(num_cpus: int, object_store_mb: int, worker_niceness: int) -> dict[str, Any]:
    # The cluster-wide settings live on the head node (workers read them from its GCS).
    return {**_node_args(num_cpus, object_store_mb),
            "_system_config": {"worker_niceness": worker_niceness}}


@contextmanager
def local_cluster(cpus_per_node: Sequence[int] = (2, 2), *, object_store_mb: int = 200,
                  worker_niceness: int = 0, connect: bool = True) -> Iterator[Any]:
    """A local Ray cluster: a head node and ``len(cpus_per_node) - 1`` worker nodes with
    ``cpus_per_node[i]`` logical CPUs and ``object_store_mb`` MiB of object store each.

    ``worker_niceness``: the Unix niceness of the Ray workers (env runners). Ray's own default,
    15, keeps a driver responsive beside them, but on a machine shared with other jobs it
    starves them: building a 2-runner PPO here took 223 s at niceness 15 with a load of 5 on
    2 cores. 0 lets them compete as equals.

    Yields the ``ray.cluster_utils.Cluster`` (``.address`` for ``ray.init``), with the driver
    connected when ``connect``. On exit, even after an error: ``ray.shutdown()`` and every node
    removed (its processes killed).
    """
    import ray
    from ray.cluster_utils import Cluster

    cpus = check_counts("cpus_per_node", tuple(cpus_per_node))
    check_count("object_store_mb", object_store_mb, 75)    # Ray's minimum object store
    if ray.is_initialized():
        raise RuntimeError("Ray is already initialized in this process: call ray.shutdown() "
                           "before starting a local cluster")
    cluster = Cluster(shutdown_at_exit=True)
    try:
        cluster.add_node(**_head_args(cpus[0], object_store_mb, worker_niceness))
        for num_cpus in cpus[1:]:
            cluster.add_node(**_node_args(num_cpus, object_store_mb))
        cluster.wait_for_nodes()
        if connect:
            ray.init(address=cluster.address, log_to_driver=False)
        yield cluster
    finally:
        ray.shutdown()
        cluster.shutdown()


def runner_node_id(env_runner: Any = None) -> str:
    """The Ray node id of the process it runs in (``foreach_env_runner`` passes the runner)."""
    import ray

    return ray.get_runtime_context().get_node_id()


def alive_node_ids() -> list[str]:
    """The ids of the alive nodes of the cluster the driver is connected to."""
    import ray

    return sorted(node["NodeID"] for node in ray.nodes() if node["Alive"])
