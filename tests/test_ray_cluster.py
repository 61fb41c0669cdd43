"""The ray executor on a local multi-node Ray cluster (ray.cluster_utils.Cluster): the same rows as
the local executor, and a cell whose node dies is run again on another node."""

from __future__ import annotations

import os
import threading
import time

import pandas as pd
import pytest

from sncosim.runner.matrix import run_matrix
from sncosim.runner.spec import parse_matrix
from tests.test_matrix import scenario_file, stable

ray = pytest.importorskip("ray")
pytest.importorskip("libsumo")
from ray.cluster_utils import Cluster  # noqa: E402

_RAY_ADDRESS = os.environ.get("RAY_ADDRESS")


def _cluster(worker_nodes: int):
    """A head node without CPUs (it only schedules) and ``worker_nodes`` one-CPU nodes."""
    if ray.is_initialized():
        ray.shutdown()
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    c.saved_ray_address = _RAY_ADDRESS  # Cluster exports RAY_ADDRESS; later tests must not join a dead one
    nodes = [c.add_node(num_cpus=1) for _ in range(worker_nodes)]
    c.wait_for_nodes()
    return c, nodes


def _shutdown(c) -> None:
    ray.shutdown()
    c.shutdown()
    if c.saved_ray_address is None:
        os.environ.pop("RAY_ADDRESS", None)
    else:
        os.environ["RAY_ADDRESS"] = c.saved_ray_address


def test_cluster_rows_equal_local_executor(tmp_path):
    scenario_file(tmp_path, "s", egos=1, duration_s=1.0)
    spec = parse_matrix({"name": "m", "scenarios": ["s.toml"], "planners": ["idm", "expert"]}, "m", tmp_path)
    local = run_matrix(spec, tmp_path / "local", executor="local", workers=2, progress=False, report=False)
    c, _ = _cluster(2)
    try:
        on_cluster = run_matrix(spec, tmp_path / "ray", executor="ray", ray_address=c.address, progress=False,
                                report=False)
        assert len([n for n in ray.nodes() if n["Alive"]]) == 3  # joined the cluster, did not start its own
    finally:
        _shutdown(c)
    assert len(on_cluster.results) == 2 and (on_cluster.results["status"] == "ok").all()
    pd.testing.assert_frame_equal(stable(on_cluster.results), stable(local.results))


def test_cell_of_a_dead_node_is_run_again_on_another(tmp_path):
    # ~10 s of SUMO warm-up: time to kill the node while the cell runs there
    scenario_file(tmp_path, "slow", egos=1, duration_s=1.0, warmup_s=3000.0)
    spec = parse_matrix({"name": "m", "scenarios": ["slow.toml"], "planners": ["idm"]}, "m", tmp_path)
    c, nodes = _cluster(2)
    killed: list = []

    def kill_the_cells_node():
        """Once a node's CPU is taken (the cell runs there), kill that node (not gracefully)."""
        from ray._private.state import available_resources_per_node  # no public per-node view in Ray 2.x

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if ray.is_initialized():
                free = available_resources_per_node()
                busy = [n for n in nodes if free.get(n.node_id, {}).get("CPU", 0.0) < 1.0]
                if len(busy) == 1:
                    time.sleep(2.0)  # the worker has started the cell
                    c.remove_node(busy[0], allow_graceful=False)
                    killed.append(busy[0].node_id)
                    return
            time.sleep(0.1)

    t = threading.Thread(target=kill_the_cells_node, daemon=True)
    t.start()
    try:
        run = run_matrix(spec, tmp_path / "ray", executor="ray", ray_address=c.address, progress=False,
                         report=False)
    finally:
        t.join(10)
        _shutdown(c)
    assert killed, "the cell never started"
    row = run.results.iloc[0]
    assert row["status"] == "ok", row["error"]
