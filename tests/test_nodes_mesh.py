"""Issue 17, item 9: a reset that loads a new mesh does not freeze the simulator (the mesh is
processed outside its lock while the loop keeps publishing /clock and /joint_states), and the
per-object simulator cache is bounded (sim_cache_size)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_domain import set_ros_domain

from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, qos

pytestmark = pytest.mark.slow  # a node process and a mesh to process (~5-20 s)

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
DOMAIN_ID = 93
GUARD_S = 180.0  # hang guard (wall s)
# The longest wait between joint states while the mesh is processed, as a share of the reset's
# wall time (both stretch alike with the machine's load, so the bound is not a timed test).
# Before the mesh moved off the simulator's thread a 4k-face torus froze them for the whole
# reset (6 s); since, the longest gap is 0.65-0.8 s of a 5-7 s reset (2-core Xeon, 2026-12-18,
# quiet and loaded): the compile of the new model still holds the interpreter that long.
MAX_GAP_SHARE = 0.3


def test_mesh_loading_keeps_the_clock_and_the_cache_is_bounded(tmp_path) -> None:
    import trimesh
    from sensor_msgs.msg import JointState

    mesh = tmp_path / "torus.stl"
    trimesh.creation.torus(
        major_radius=0.04, minor_radius=0.015, major_sections=32, minor_sections=16
    ).export(mesh)
    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, DOMAIN_ID)
        mp.setenv("GRASP_STACK_CACHE", str(tmp_path / "cache"))  # processed here, not cached
        overrides = [
            "lockstep:=false",
            "lockstep_on_command:=false",
            "real_time_factor:=1.0",
            "sim_cache_size:=2",
        ]
        sim = start_node("sim_node", DOMAIN_ID, PARAMS, overrides, keep=200)
        client = StackClient(domain_id=DOMAIN_ID, name="mesh_test")
        arrivals: list[float] = []
        lock = threading.Lock()

        def on_js(_msg) -> None:
            with lock:
                arrivals.append(time.monotonic())

        try:
            client.node.create_subscription(JointState, contract.JOINT_STATES, on_js, qos.STATE_QOS)

            def alive() -> None:
                assert sim.returncode is None, "\n".join(sim.tail)

            client.wait_ready(GUARD_S, alive, nodes=["sim_node"])
            t0 = time.monotonic()
            info = client.reset(object=str(mesh), timeout=GUARD_S)
            t1 = time.monotonic()
            assert info["object"]["name"] == "torus", info
            with lock:
                during = np.array([t for t in arrivals if t0 <= t <= t1] + [t0, t1])
            gaps = np.diff(np.sort(during))
            assert gaps.max() < MAX_GAP_SHARE * (t1 - t0), (
                f"/joint_states stopped for {gaps.max():.2f} s during a {t1 - t0:.1f} s reset"
            )
            for name in ("013_apple", "005_tomato_soup_can", "cube"):
                client.reset(object=name, timeout=GUARD_S)
            deadline = time.monotonic() + GUARD_S
            while (client.stats.get("sim_node") or {}).get("sims_evicted", 0) < 2:
                assert time.monotonic() < deadline, client.stats.get("sim_node")
                time.sleep(0.1)
            st = client.stats["sim_node"]
            assert st["sims_built"] - st["sims_evicted"] <= 3, st  # the bound (+ the running one)
            alive()
        finally:
            client.close()
            stop_children([sim], 5.0, print)
    assert sim.returncode == 0, "\n".join(sim.tail)
