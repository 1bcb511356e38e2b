"""Two stacks side by side on one ROS domain, under /robot1 and /robot2 (issue 17): every topic
and service (and /clock, remapped) resolves in the node's namespace, so neither stack sees the
other's messages; each node reports its health on /diagnostics under its full name."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
from ros_domain import set_ros_domain

from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, nodekit

pytestmark = pytest.mark.slow  # six node processes

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
DOMAIN_ID = 92
SPACES = ("/robot1", "/robot2")
OVERRIDES = {
    "sim_node": ["real_time_factor:=1.0"],
    "perception_node": [],
    "policy_node": ["policy:=scripted"],
}
GUARD_S = 90.0  # hang guard (wall s)


@pytest.fixture(scope="module")
def stacks():
    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, DOMAIN_ID)
        children = [
            start_node(exe, DOMAIN_ID, PARAMS, ov, keep=200, namespace=ns)
            for ns in SPACES
            for exe, ov in OVERRIDES.items()
        ]
        clients = {
            ns: StackClient(domain_id=DOMAIN_ID, name="ns_test", namespace=ns) for ns in SPACES
        }

        def alive() -> None:
            for c in children:
                assert c.returncode is None, "\n".join(c.tail)

        try:
            for c in clients.values():
                c.wait_ready(GUARD_S, alive)
            yield clients, children, alive
        finally:
            for c in clients.values():
                c.close()
            stop_children(children, 5.0, print)
    for c in children:
        assert c.returncode == 0, f"{c.label} exited with {c.returncode}:\n" + "\n".join(c.tail)


def test_two_namespaced_stacks_are_isolated(stacks) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from grasp_msgs_py import qos

    clients, children, alive = stacks
    c1, c2 = clients["/robot1"], clients["/robot2"]
    diag: dict[str, int] = {}
    lock = threading.Lock()

    def on_diag(msg) -> None:
        with lock:
            for st in msg.status:
                diag[st.name] = st.level

    c1.node.create_subscription(DiagnosticArray, nodekit.DIAGNOSTICS, on_diag, qos.STATE_QOS)
    # different episodes in each: robot2 is reset twice
    i1 = c1.reset(object="cube", x=0.35, y=0.0, seed=1)
    c2.reset(object="cube", x=0.45, y=0.1, seed=2)
    i2 = c2.reset(object="cube", x=0.45, y=0.1, seed=3)
    assert i2["episode"] == i1["episode"] + 1
    for c, info in ((c1, i1), (c2, i2)):
        got = c.wait_for(
            lambda d, e=info["episode"]: d["episode"] == e and d["t"] >= 1.0, GUARD_S, alive
        )
        assert got is not None, "a namespaced stack does not advance"
    assert c1.contact["episode"] == i1["episode"] and c2.contact["episode"] == i2["episode"]
    n = c1.node
    for topic in (contract.COMMAND, contract.OBSERVATION, contract.CAMERA_POINTS[0], "/clock"):
        assert not n.get_publishers_info_by_topic(topic), f"{topic} has root publishers"
        for ns in SPACES:
            pubs = n.get_publishers_info_by_topic(ns + topic)
            assert pubs and all(p.node_namespace == ns for p in pubs), (ns + topic, pubs)
    # neither stack dropped the other's stamps: their clocks and streams never met
    for c in (c1, c2):
        for exe in ("perception_node", "policy_node", "sim_node"):
            deadline = time.monotonic() + GUARD_S
            while exe not in c.stats:
                assert time.monotonic() < deadline, f"no ~/stats of {exe} in {c.namespace}"
                time.sleep(0.1)
            dropped = c.stats[exe].get("dropped", {})
            assert not dropped, (c.namespace, exe, json.dumps(dropped))
    deadline = time.monotonic() + GUARD_S
    want = {f"{ns}/{exe}" for ns in SPACES for exe in OVERRIDES}
    while not want <= set(diag):
        assert time.monotonic() < deadline, f"/diagnostics lacks {want - set(diag)}"
        time.sleep(0.1)
    alive()
