"""Bad input to each node: a clear log line (or error response), the input dropped and counted,
and the node keeps publishing. Each node runs alone in its own ROS domain, the test playing the
rest of the stack, so every message it sees is under the test's control."""

from __future__ import annotations

import array
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, hand, obs_layout, qos, services
from grasp_msgs_py import convert as cv

pytestmark = pytest.mark.slow  # node processes (the fast tier: -m "not slow")

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
DOMAINS = {"sim_node": 81, "perception_node": 82, "policy_node": 83}
OVERRIDES = {
    "sim_node": ["lockstep:=false", "lockstep_on_command:=false", "real_time_factor:=1.0"],
    "perception_node": [],
    "policy_node": ["policy:=scripted"],
}


class Inbox:
    """Messages of one topic, kept with their arrival order."""

    def __init__(self, client: StackClient, msg_type, topic: str, qos_profile) -> None:
        self.msgs: list = []
        self.cond = threading.Condition()
        client.node.create_subscription(msg_type, topic, self._on, qos_profile)

    def _on(self, msg) -> None:
        with self.cond:
            self.msgs.append(msg)
            self.cond.notify_all()

    def wait(self, pred, timeout: float = 15.0, start: int = 0):
        """The first message from index `start` on satisfying pred, or fail."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for m in self.msgs[start:]:
                    if pred(m):
                        return m
                left = deadline - time.monotonic()
                assert left > 0, "no matching message arrived"
                self.cond.wait(left)

    def __len__(self) -> int:
        with self.cond:
            return len(self.msgs)


def wait_log(child, text: str, timeout: float = 10.0, since: int = 0) -> str:
    """The first line of the node's output (from line `since` on) containing `text`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for line in list(child.tail)[since:]:
            if text in line:
                return line
        time.sleep(0.05)
    raise AssertionError(f"no log line with {text!r} from {child.label}:\n" + "\n".join(child.tail))


@pytest.fixture(scope="module")
def stack():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        mp.delenv("ROS_STATIC_PEERS", raising=False)
        children = {
            exe: start_node(exe, d, PARAMS, OVERRIDES[exe], keep=None) for exe, d in DOMAINS.items()
        }
        clients = {
            exe: StackClient(domain_id=d, name=f"bad_input_test_{d}") for exe, d in DOMAINS.items()
        }
        try:
            deadline = time.monotonic() + 60
            for exe, c in clients.items():
                while exe not in c.node.get_node_names():
                    assert children[exe].returncode is None, "\n".join(children[exe].tail)
                    assert time.monotonic() < deadline, f"{exe} did not come up"
                    time.sleep(0.1)
            yield children, clients
        finally:
            for c in clients.values():
                c.close()
            stop_children(list(children.values()), 5.0, print)
    for c in children.values():
        assert c.returncode == 0, f"{c.label} exited with {c.returncode}:\n" + "\n".join(c.tail)


def wait_matched(pub, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, f"nobody subscribes to {pub.topic_name}"
        time.sleep(0.05)


def stats_of(client: StackClient, node: str, timeout: float = 10.0) -> dict:
    """The node's next ~/stats message."""
    from std_msgs.msg import String

    inbox = Inbox(client, String, f"/{node}/stats", qos.STATE_QOS)
    return json.loads(inbox.wait(lambda m: True, timeout).data)


# --- perception ------------------------------------------------------------------------------
def _cube_points(n: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points on the top of a 7 cm cube at x = 0.3 (red) and some ground around it (grey)."""
    rng = np.random.default_rng(seed)
    top = np.c_[rng.uniform(0.265, 0.335, n), rng.uniform(-0.035, 0.035, n), np.full(n, 0.07)]
    ground = np.c_[rng.uniform(0.2, 0.4, n), rng.uniform(-0.1, 0.1, n), np.zeros(n)]
    xyz = np.concatenate([top, ground])
    rgb = np.concatenate([np.tile([255, 0, 0], (n, 1)), np.tile([153, 153, 153], (n, 1))])
    return xyz, rgb.astype(np.uint8)


def test_perception_bad_input(stack) -> None:
    from sensor_msgs.msg import JointState, PointCloud2, PointField
    from std_msgs.msg import String

    children, clients = stack
    node, client = children["perception_node"], clients["perception_node"]
    n = client.node
    info = n.create_publisher(String, services.OBJECT_INFO, qos.LATCHED_QOS)
    js = n.create_publisher(JointState, contract.JOINT_STATES, qos.STATE_QOS)
    clouds = [n.create_publisher(PointCloud2, t, qos.SENSOR_QOS) for t in contract.CAMERA_POINTS]
    obs = Inbox(client, JointState, contract.OBSERVATION, qos.OBSERVATION_QOS)
    for p in (info, js, *clouds):
        wait_matched(p)
    info.publish(
        String(
            data=json.dumps(
                {"episode": 1, "reset_ns": 0, "object": {"name": "cube", "rgba": [1, 0, 0, 1]}}
            )
        )
    )
    wait_log(node, "state -> running")
    zeros = np.zeros(len(hand.ALL_JOINTS))
    xyz, rgb = _cube_points()

    def frame(t: float, xyz=xyz, rgb=rgb) -> None:
        js.publish(cv.joint_state_to_msg(hand.ALL_JOINTS, zeros, zeros, zeros, t))
        time.sleep(0.02)
        for i, pub in enumerate(clouds):
            half = slice(i, None, 2)
            pub.publish(cv.cloud_to_msg(xyz[half], rgb[half], contract.WORLD_FRAME, t))

    def obs_at(t: float, start: int = 0):
        ns = cv.stamp_to_ns(cv.stamp_from_seconds(t))
        return obs.wait(lambda m: cv.stamp_to_ns(m.header.stamp) == ns, start=start)

    frame(1.0)
    first = cv.msg_to_obs(obs_at(1.0), obs_layout.SIZE, obs_layout.VERSION)[0]
    assert first[obs_layout.SLICES["valid"]][0] == 1.0  # the cube's 200 top points seen

    # clouds the node cannot use: each logged, dropped, counted
    good = cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, 2.0)
    no_z = cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, 2.0)
    no_z.fields = [f for f in no_z.fields if f.name != "z"]
    clouds[0].publish(no_z)
    wait_log(node, "lacks field(s) ['z']")
    no_rgb = cv.cloud_to_msg(xyz, None, contract.WORLD_FRAME, 2.0)
    clouds[0].publish(no_rgb)
    wait_log(node, "no rgb/rgba field")
    short = cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, 2.0)
    short.data = array.array("B", bytes(good.data)[:-16])
    clouds[0].publish(short)
    wait_log(node, "PointCloud2 data has")
    clouds[0].publish(cv.cloud_to_msg(xyz, rgb, "camera_1_optical", 2.0))
    wait_log(node, "frame_id 'camera_1_optical'")
    odd = cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, 2.0)
    odd.fields = [
        PointField(name=f.name, offset=f.offset, datatype=PointField.FLOAT64, count=1)
        for f in odd.fields
    ]
    clouds[0].publish(odd)
    wait_log(node, "field 'rgb' must be FLOAT32 or UINT32")

    # NaN-only and empty clouds are valid input: an observation that sees no object
    nan_xyz = np.full((50, 3), np.nan)
    frame(3.0, nan_xyz, np.zeros((50, 3), np.uint8))
    vec = cv.msg_to_obs(obs_at(3.0), obs_layout.SIZE, obs_layout.VERSION)[0]
    assert vec[obs_layout.SLICES["valid"]][0] == 0.0 and np.isfinite(vec).all()
    frame(4.0, np.zeros((0, 3)), np.zeros((0, 3), np.uint8))
    vec = cv.msg_to_obs(obs_at(4.0), obs_layout.SIZE, obs_layout.VERSION)[0]
    assert vec[obs_layout.SLICES["valid"]][0] == 0.0 and np.isfinite(vec).all()

    # joint states with unknown / missing names or non-finite values
    names = list(hand.ALL_JOINTS)
    js.publish(cv.joint_state_to_msg(names + ["elbow"], np.zeros(13), None, np.zeros(13), 4.5))
    wait_log(node, "unknown ['elbow']")
    js.publish(cv.joint_state_to_msg(names[:-1], np.zeros(11), None, np.zeros(11), 4.5))
    wait_log(node, "missing ['f3_dist']")
    bad = zeros.copy()
    bad[5] = np.nan
    js.publish(cv.joint_state_to_msg(names, bad, None, zeros, 4.5))
    wait_log(node, "non-finite position or effort")
    js.publish(cv.joint_state_to_msg(names, zeros, None, None, 4.5))
    wait_log(node, "needs position and effort")
    info.publish(String(data="{not json"))
    wait_log(node, "dropped object info")

    # and it still perceives
    start = len(obs)
    frame(5.0)
    vec = cv.msg_to_obs(obs_at(5.0, start), obs_layout.SIZE, obs_layout.VERSION)[0]
    assert vec[obs_layout.SLICES["valid"]][0] == 1.0
    dropped = stats_of(client, "perception_node")["dropped"]
    assert dropped.get("bad_cloud", 0) >= 5 and dropped.get("bad_joint_state", 0) >= 4, dropped
    assert node.returncode is None


# --- policy ----------------------------------------------------------------------------------
def test_policy_bad_input_and_hold(stack) -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    children, clients = stack
    node, client = children["policy_node"], clients["policy_node"]
    n = client.node
    layout = n.create_publisher(String, contract.OBSERVATION_LAYOUT, qos.LATCHED_QOS)
    obs = n.create_publisher(JointState, contract.OBSERVATION, qos.OBSERVATION_QOS)
    clock = n.create_publisher(Clock, contract.CLOCK, qos.CLOCK_QOS)
    cmds = Inbox(client, JointState, contract.COMMAND, qos.COMMAND_QOS)
    for p in (layout, obs):
        wait_matched(p)
    layout.publish(cv.layout_to_msg(obs_layout.describe()))
    wait_log(node, "matches the policy's")
    vec = np.zeros(obs_layout.SIZE)
    vec[obs_layout.SLICES["d"]] = 1.0

    def send(t: float, v=vec, version=obs_layout.VERSION) -> None:
        clock.publish(Clock(clock=cv.stamp_from_seconds(t)))
        obs.publish(cv.obs_to_msg(v, t, version))

    def cmd_at(t: float, start: int = 0):
        ns = cv.stamp_to_ns(cv.stamp_from_seconds(t))
        return cmds.wait(lambda m: cv.stamp_to_ns(m.header.stamp) == ns, start=start)

    send(1.0)
    a, _ = cv.msg_to_command(cmd_at(1.0))
    assert np.isfinite(a).all()

    send(1.04, version="grasp-obs-v0")
    wait_log(node, "layout version 'grasp-obs-v0', expected 'grasp-obs-v1'")
    send(1.08, v=np.zeros(10))
    wait_log(node, "observation has 10 values, expected 174")
    nan = vec.copy()
    nan[3] = np.nan
    send(1.12, v=nan)
    wait_log(node, "non-finite values at indices [3]")
    # a foreign layout (another publisher's) is counted but disables nothing (issue 17):
    # every observation carries its own version
    layout.publish(String(data=json.dumps({"version": "grasp-obs-v9", "size": 12})))
    wait_log(node, "does not match the policy's")
    start = len(cmds)
    send(1.16)
    cmd_at(1.16, start)
    since = len(node.tail)
    layout.publish(cv.layout_to_msg(obs_layout.describe()))
    wait_log(node, "matches the policy's", since=since)

    start = len(cmds)
    send(1.2)
    cmd_at(1.2, start)  # still answering
    # observations stop while the clock runs on: the node holds still (wrist zero)
    start = len(cmds)
    for k in range(1, 40):
        clock.publish(Clock(clock=cv.stamp_from_seconds(1.2 + 0.05 * k)))
        time.sleep(0.01)
    hold = cmds.wait(lambda m: cv.seconds_from_stamp(m.header.stamp) > 1.75, start=start)
    a, _ = cv.msg_to_command(hold)
    assert np.all(a[:3] == 0.0), a
    wait_log(node, "state -> holding")
    dropped = stats_of(client, "policy_node")["dropped"]
    assert dropped.get("bad_observation", 0) >= 3 and dropped.get("foreign_layout", 0) >= 1
    assert node.returncode is None


# --- simulator -------------------------------------------------------------------------------
def test_sim_bad_commands_and_requests(stack) -> None:
    from sensor_msgs.msg import JointState

    children, clients = stack
    node, client = children["sim_node"], clients["sim_node"]
    n = client.node
    cmd = n.create_publisher(JointState, contract.COMMAND, qos.COMMAND_QOS)
    states = Inbox(client, JointState, contract.JOINT_STATES, qos.STATE_QOS)
    wait_matched(cmd)
    assert client.wait_for(lambda c: c.get("episode") == 1, 20.0) is not None
    stamp = cv.stamp_from_seconds(0.0)
    names = list(contract.COMMAND_NAMES)

    def raw(values, nm=names) -> JointState:
        msg = JointState(name=list(nm))
        msg.header.stamp = stamp
        msg.position = array.array("d", np.asarray(values, float).tobytes())
        return msg

    cmd.publish(raw([np.nan, 0, 0, 0, 0, 0, 0]))
    wait_log(node, "not finite or outside [-1, 1]: {'vx': nan}")
    cmd.publish(raw([0, 1e9, 0, 0, 0, 0, 0]))
    wait_log(node, "{'vy': 1000000000.0}")
    cmd.publish(raw(np.zeros(8), names + ["elbow"]))
    wait_log(node, "unknown ['elbow']")
    cmd.publish(raw(np.zeros(6), names[:-1]))
    wait_log(node, "missing ['f3']")
    cmd.publish(JointState(name=names))
    wait_log(node, "command JointState has no position values")

    before = client.contact["episode"]
    refusals = [
        (contract.SRV_RESET, {"x": 5.0, "y": 0.0}, "x=5 is outside"),
        (contract.SRV_RESET, {"x": 0.17, "y": 0.0}, "would overlap the hand"),
        (contract.SRV_RESET, {"object": "no_such_object"}, "neither a known object"),
        (contract.SRV_RESET, {"colour": "red"}, "unknown argument(s) colour"),
        (contract.SRV_DISTURB, {"kind": "explode"}, "kind='explode'"),
        (contract.SRV_DISTURB, {"kind": "push", "vector": [0.0, 9.0, 0.0]}, "exceeds 5 m/s"),
        (contract.SRV_DISTURB, {"kind": "force", "vector": [0.0, 0.0, 5.0]}, "needs duration"),
        (contract.SRV_LIFT_TEST, {"test": "wobble"}, "test='wobble'"),
    ]
    for srv, args, text in refusals:
        ok, reason = client.request(srv, **args)
        assert not ok and text in reason, (srv, args, reason)
        wait_log(node, text)
    resp = client.call(contract.SRV_STEP)
    assert not resp.success and "lockstep is off" in resp.message
    # nothing changed: same episode, and the simulator keeps publishing
    assert client.contact["episode"] == before
    start = len(states)
    states.wait(lambda m: True, start=start)
    # a valid command is still applied, then the watchdog stops the wrist when commands stop
    now = states.msgs[-1].header.stamp
    since = len(node.tail)
    cmd.publish(cv.command_to_msg(np.array([0.2, 0, 0, 0, 0, 0, 0]), now))
    wait_log(node, "state -> running", since=since)
    wait_log(node, "state -> stale: no command for", since=since)
    stats = stats_of(client, "sim_node")
    assert stats["dropped"].get("bad_command", 0) >= 5, stats
    assert stats["watchdog_holds"] >= 1, stats
    # a close-fingers start tells the policy node to start its filter at the curled fingers
    info = client.reset(object="cube", initial_state="close_fingers", seed=3)
    start = np.asarray(info["filter_start"])
    assert (start[:3] == 0).all() and (start[4:] >= 0.75).all(), start
    assert node.returncode is None
    # an armed push: a second one is refused while it waits, a reset discards it
    armed = client.disturb(kind="push", vector=[0.0, 0.5, 0.0], within=0.001)
    assert armed["armed"], armed
    ok, reason = client.request(
        contract.SRV_DISTURB, kind="push", vector=[0.0, 0.5, 0.0], within=0.01
    )
    assert not ok and "a push is armed already" in reason, reason
    assert client.wait_for(lambda c: c.get("armed") is True, 10.0) is not None
    since = len(node.tail)
    info = client.reset(object="cube", seed=4)
    wait_log(node, "the reset discards the armed push", since=since)
    c = client.wait_for(lambda c: c.get("episode") == info["episode"], 10.0)
    assert c is not None and c["armed"] is False and c["disturbance"] is None, c
    assert node.returncode is None
