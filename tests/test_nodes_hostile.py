"""Issue 17: the three nodes as processes (the stack.yaml: lockstep on commands) against what
a real ROS graph does to them: odd stamps, foreign messages, values beyond float32, stale
commands, a dead partner, restarts. After each bad input the stack must keep answering valid
input (the next real cloud gets its command, within a few control periods of simulated time)
and the drop must be counted by reason on the node's ~/stats. Restarting each node in turn, the
stack recovers by itself within 50 control periods of simulated time after the restarted
node's first message. Wall-clock limits are hang guards only (GUARD_S, far above the expected).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_domain import set_ros_domain

from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, obs_layout, qos, services, time_rule
from grasp_msgs_py import convert as cv

pytestmark = pytest.mark.slow  # node processes (the fast tier: -m "not slow")

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
DOMAIN_ID = 91  # (92, 93: the namespaced stacks' test)
OVERRIDES = {
    "sim_node": ["real_time_factor:=2.0"],
    "perception_node": [],
    "policy_node": ["policy:=scripted"],
}
PERIOD_NS = int(round(time_rule.CONTROL_PERIOD_S * 1e9))
RECOVERY_PERIODS = 50  # the bound for a restarted node
ANSWER_PERIODS = time_rule.WATCHDOG_PERIODS  # for a bad input: within one watchdog period
GUARD_S = 60.0  # hang guard (wall s); the expected times are a few seconds at most
RESEND_S = 3.0  # a bad message not counted within this is sent again (see sent_until_dropped)


class Harness:
    """The test's view of the graph: every command, contact state (one per period end: the
    stamp of that period's clouds), observation, palm pose and joint-state stamp."""

    def __init__(self, client: StackClient) -> None:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        self.client = client
        self.node = client.node
        self.cond = threading.Condition()
        self.commands: dict[int, float] = {}  # answered stamp -> wall time it came
        self.contacts: list[int] = []  # period-end stamps, in arrival order
        self.timeline_start = 0  # index of the first contact of the simulator's current clock
        self.observations: list[int] = []
        self.palm: list[tuple[int, np.ndarray, float]] = []
        self.js_ns = -1
        self.children: dict | None = None  # the stack's node processes (for dump), once known
        n = self.node
        n.create_subscription(JointState, contract.COMMAND, self._on_cmd, qos.WATCH_QOS)
        n.create_subscription(String, services.CONTACT_STATE, self._on_contact, qos.WATCH_QOS)
        n.create_subscription(JointState, contract.OBSERVATION, self._on_obs, qos.WATCH_QOS)
        n.create_subscription(PoseStamped, contract.PALM_POSE, self._on_palm, qos.WATCH_QOS)
        n.create_subscription(JointState, contract.JOINT_STATES, self._on_js, qos.STATE_QOS)

    def _on_cmd(self, msg) -> None:
        if msg.header.frame_id == contract.HOLD_FRAME:
            return
        with self.cond:
            self.commands.setdefault(cv.stamp_to_ns(msg.header.stamp), time.monotonic())
            self.cond.notify_all()

    def _on_contact(self, msg) -> None:
        doc = json.loads(msg.data)
        ns = int(round(doc["stamp"] * 1e9))
        with self.cond:
            if self.contacts and ns < self.contacts[-1]:  # a restarted simulator's new clock
                self.timeline_start = len(self.contacts)
            self.contacts.append(ns)
            self.cond.notify_all()

    def _on_obs(self, msg) -> None:
        with self.cond:
            self.observations.append(cv.stamp_to_ns(msg.header.stamp))
            self.cond.notify_all()

    def _on_palm(self, msg) -> None:
        pos, quat = cv.msg_to_pose(msg)
        yaw = 2.0 * np.arctan2(quat[3], quat[0])
        with self.cond:
            self.palm.append((cv.stamp_to_ns(msg.header.stamp), np.r_[pos, yaw], time.monotonic()))

    def _on_js(self, msg) -> None:
        with self.cond:
            self.js_ns = cv.stamp_to_ns(msg.header.stamp)

    def sim_ns(self) -> int:
        with self.cond:
            return self.contacts[-1] if self.contacts else -1

    def wait(self, pred, what: str, guard: float = GUARD_S):
        deadline = time.monotonic() + guard
        with self.cond:
            while True:
                out = pred()
                if out is not None and out is not False:
                    return out
                left = deadline - time.monotonic()
                assert left > 0, f"hang guard: {what} not within {guard:g} s wall\n{self.dump()}"
                self.cond.wait(min(left, 0.2))

    def dump(self) -> str:
        """What the graph was doing (for a hang guard's message): the last period ends and
        whether each got its command, each node's latest ~/stats and its log tail."""
        ends = [
            f"{c / 1e9:.3f}{'' if c in self.commands else ' (unanswered)'}"
            for c in self.contacts[-12:]
        ]
        lines = [f"last period ends: {', '.join(ends)}"]
        lines += [f"{n}: {json.dumps(st)}" for n, st in sorted(self.client.stats.items())]
        for exe, child in (self.children or {}).items():
            lines += [f"--- {exe} (exit {child.returncode}), last lines:", *list(child.tail)[-15:]]
        return "\n".join(lines)

    def answered_after(self, after_ns: int, periods: int = 10, start: int | None = None) -> int:
        """Wait until `periods` period ends after `after_ns` (of the contact states from index
        `start` on) all got their command; return the stamp of the first answered one."""

        first = self.timeline_start if start is None else start  # an old clock's stamps repeat

        def done():
            later = sorted({c for c in self.contacts[first:] if c > after_ns})
            if len(later) < periods:
                return None
            if all(c in self.commands for c in later[: periods - 1]):
                return next(c for c in later if c in self.commands)
            return None

        return self.wait(done, f"{periods} answered periods after {after_ns / 1e9:.3f} s")

    def keeps_answering(self, since_ns: int) -> None:
        """The next real cloud after a bad input gets its command within one watchdog period
        of simulated time, and the stack goes on answering."""
        first = self.answered_after(since_ns)
        assert first - since_ns <= ANSWER_PERIODS * PERIOD_NS, (first, since_ns)


def stats_drop(client: StackClient, node: str, reason: str, before: int, guard: float = GUARD_S):
    """Wait for ~/stats of `node` to count more drops of `reason` than `before`."""
    deadline = time.monotonic() + guard
    while time.monotonic() < deadline:
        n = dropped(client, node, reason)
        if n > before:
            return n
        time.sleep(0.1)
    raise AssertionError(f"{node} did not count a {reason} drop: {client.stats.get(node)}")


def sent_until_dropped(
    client: StackClient, node: str, reason: str, before: int, send, guard: float = GUARD_S
) -> int:
    """send() again every RESEND_S until `node` counts more `reason` drops than `before`: a
    best-effort message sent before the subscriber has matched the new publisher is lost."""
    deadline = time.monotonic() + guard
    while True:
        send()
        try:
            return stats_drop(client, node, reason, before, min(RESEND_S, guard))
        except AssertionError:
            if time.monotonic() > deadline:
                raise


def dropped(client: StackClient, node: str, reason: str) -> int:
    doc = client.stats.get(node) or {}
    return int((doc.get("dropped") or {}).get(reason, 0))


def count(client: StackClient, node: str, key: str) -> int:
    return int((client.stats.get(node) or {}).get(key, 0))


def fresh_stats(client: StackClient, node: str, guard: float = GUARD_S) -> dict:
    """The node's next ~/stats message (they come every stats_period_s)."""
    old = client.stats.get(node)
    deadline = time.monotonic() + guard
    while client.stats.get(node) is old:
        assert time.monotonic() < deadline, f"no ~/stats from {node}"
        time.sleep(0.05)
    return client.stats[node]


class Stack:
    def __init__(self, domain: int) -> None:
        self.domain = domain
        self.children = {exe: self.start(exe) for exe in OVERRIDES}

    def start(self, exe: str):
        return start_node(exe, self.domain, PARAMS, OVERRIDES[exe], keep=400)

    def stop(self, exe: str) -> None:
        child = self.children[exe]
        stop_children([child], 5.0, print)
        assert child.returncode == 0, f"{exe} exited {child.returncode}:\n" + "\n".join(child.tail)

    def restart(self, exe: str) -> None:
        self.stop(exe)
        self.children[exe] = self.start(exe)

    def alive(self) -> None:
        for exe, c in self.children.items():
            assert c.returncode is None, f"{exe} died:\n" + "\n".join(c.tail)


@pytest.fixture(scope="module")
def stack():
    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, DOMAIN_ID)
        s = Stack(DOMAIN_ID)
        client = StackClient(domain_id=DOMAIN_ID, name="hostile_test")
        try:
            h = Harness(client)
            h.children = s.children
            client.wait_ready(GUARD_S, s.alive)
            info = client.reset(object="cube", x=0.35, y=0.05, seed=1)
            h.answered_after(info["reset_ns"], 5)
            yield s, client, h
        finally:
            client.close()
            stop_children(list(s.children.values()), 5.0, print)
    for exe, c in s.children.items():
        assert c.returncode == 0, f"{exe} exited with {c.returncode}:\n" + "\n".join(c.tail)


def _cloud_pair(stamp_ns: int, xyz=None):
    rng = np.random.default_rng(stamp_ns % 1000)
    if xyz is None:
        xyz = np.c_[rng.uniform(0.2, 0.4, 60), rng.uniform(-0.1, 0.1, 60), np.zeros(60)]
    rgb = np.tile(np.array([[153, 153, 153]], np.uint8), (len(xyz), 1))
    st = cv.stamp_from_ns(stamp_ns)
    return [cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, st) for _ in contract.CAMERA_POINTS]


def _send_clouds(pubs: dict, msgs) -> None:
    for pub, msg in zip(pubs["clouds"], msgs, strict=False):
        pub.publish(msg)
        time.sleep(0.05)  # clouds are best effort, depth 2: no burst


# --- items 1, 2, 5: stamps ahead of / behind the clock, head of line -------------------------
def test_pair_stamped_just_after_the_newest_tick_blocks_nothing(stack) -> None:
    """Item 1: a valid pair stamped 1 ms after the newest tick (4 tries)."""
    s, client, h = stack
    pubs = client.input_publishers(GUARD_S)
    reasons = ("inexact_joint_state", "late_cloud", "no_joint_state")

    def handled() -> int:  # paired with the newest older joint state, or dropped as late
        st = client.stats.get("perception_node") or {}
        return st.get("inexact_joint_state", 0) + sum(
            (st.get("dropped") or {}).get(r, 0) for r in reasons[1:]
        )

    try:
        for _ in range(4):  # each pair counted under one of `reasons` (sent again if lost)
            before, deadline = handled(), time.monotonic() + GUARD_S
            while handled() <= before:
                assert time.monotonic() < deadline, client.stats.get("perception_node")
                t = h.wait(lambda: h.js_ns if h.js_ns > 0 else None, "a joint state")
                for pub, msg in zip(pubs["clouds"], _cloud_pair(t + 1_000_000), strict=True):
                    pub.publish(msg)
                    time.sleep(0.01)
                h.keeps_answering(h.sim_ns())
                resend = time.monotonic() + RESEND_S
                while handled() <= before and time.monotonic() < resend:
                    time.sleep(0.1)
        s.alive()
    finally:
        client.destroy_publishers(pubs)


def test_stamps_far_ahead_and_behind_are_dropped_and_counted(stack) -> None:
    """Items 2 and 5: a cloud pair, an observation and a command stamped 1e6 s ahead; a cloud
    pair and a command 1 s behind the simulator's clock (the same episode)."""
    s, client, h = stack
    pubs = client.input_publishers(GUARD_S)
    try:
        h.wait(lambda: h.sim_ns() >= 1.2e9, "1.2 s of sim time")
        before = {
            ("perception_node", "future_stamp"): dropped(client, "perception_node", "future_stamp"),
            ("policy_node", "future_stamp"): dropped(client, "policy_node", "future_stamp"),
            ("sim_node", "future_command"): dropped(client, "sim_node", "future_command"),
            ("sim_node", "stale_command"): dropped(client, "sim_node", "stale_command"),
            ("perception_node", "old_stamp"): dropped(client, "perception_node", "old_stamp"),
        }
        now = h.sim_ns()
        far = now + 1_000_000 * 10**9
        go = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])  # would drive the wrist away
        sends = {
            ("perception_node", "future_stamp"): lambda: _send_clouds(pubs, _cloud_pair(far)),
            ("policy_node", "future_stamp"): lambda: pubs["obs"].publish(
                cv.obs_to_msg(np.zeros(obs_layout.SIZE), cv.stamp_from_ns(far), obs_layout.VERSION)
            ),
            ("sim_node", "future_command"): lambda: pubs["cmd"].publish(
                cv.command_to_msg(go, cv.stamp_from_ns(far))
            ),
            ("sim_node", "stale_command"): lambda: pubs["cmd"].publish(
                cv.command_to_msg(go, cv.stamp_from_ns(now - 10**9))
            ),
            ("perception_node", "old_stamp"): lambda: _send_clouds(pubs, _cloud_pair(now - 10**9)),
        }
        for (node, reason), send in sends.items():
            sent_until_dropped(client, node, reason, before[node, reason], send)
        h.keeps_answering(now)
        s.alive()
    finally:
        client.destroy_publishers(pubs)


# --- item 4: foreign layout, future episode start --------------------------------------------
def test_foreign_layout_and_future_episode_info_disable_nothing(stack) -> None:
    from std_msgs.msg import String

    s, client, h = stack
    pubs = client.input_publishers(GUARD_S)
    try:
        b_layout = dropped(client, "policy_node", "foreign_layout")
        b_info = dropped(client, "perception_node", "future_episode_info")
        b_pinfo = dropped(client, "policy_node", "future_episode_info")
        pubs["layout"].publish(String(data=json.dumps({"version": "grasp-obs-v0", "size": 99})))
        now = h.sim_ns()
        info = dict(client.info)
        info.update(episode=999, reset_ns=now + 10**15, reset_stamp=(now + 10**15) / 1e9)
        pubs["info"].publish(String(data=json.dumps(info)))
        stats_drop(client, "policy_node", "foreign_layout", b_layout)
        stats_drop(client, "perception_node", "future_episode_info", b_info)
        stats_drop(client, "policy_node", "future_episode_info", b_pinfo)
        h.keeps_answering(h.sim_ns())
        s.alive()
    finally:
        client.destroy_publishers(pubs)


# --- item 7: values beyond float32 -----------------------------------------------------------
def test_values_beyond_float32_are_refused_after_the_cast(stack) -> None:
    from sensor_msgs.msg import PointField

    s, client, h = stack
    pubs = client.input_publishers(GUARD_S)
    try:
        b_cloud = dropped(client, "perception_node", "bad_cloud")
        b_obs = dropped(client, "policy_node", "bad_observation")
        now = h.sim_ns()

        def bad_clouds() -> None:
            for big in (1e30, 3e38):  # float32 fields: finite, but their squares overflow
                xyz = np.array([[0.3, 0.0, 0.05], [big, 0.0, 0.0]])
                _send_clouds(pubs, _cloud_pair(now, xyz))
            # float64 fields of 1e39 and 1e300: finite as float64, inf as float32
            for big in (1e39, 1e300):
                msg = _cloud_pair(now)[0]
                pts = np.zeros((2, 4), "<f8")
                pts[0, :3] = [0.3, 0.0, 0.05]
                pts[1, :3] = [big, 0.0, 0.0]
                msg.fields = [
                    PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1)
                    for i, n in enumerate("xyz")
                ] + [PointField(name="rgb", offset=24, datatype=PointField.UINT32, count=1)]
                msg.point_step, msg.width, msg.row_step = 32, 2, 64
                msg.data = cv._byte_array(pts)
                _send_clouds(pubs, [msg])

        def bad_observations() -> None:
            for big in (1e30, 1e39, 1e300):
                vec = np.zeros(obs_layout.SIZE)
                vec[5] = big
                pubs["obs"].publish(cv.obs_to_msg(vec, cv.stamp_from_ns(now), obs_layout.VERSION))

        sent_until_dropped(client, "perception_node", "bad_cloud", b_cloud + 3, bad_clouds)
        sent_until_dropped(client, "policy_node", "bad_observation", b_obs + 2, bad_observations)
        h.keeps_answering(now)
        s.alive()
    finally:
        client.destroy_publishers(pubs)


# --- items 5, 6 and restarts: a dead partner, then the same node restarted -------------------
def _recovers(h: Harness, first_ns: int, start: int | None = None) -> None:
    """Steady answers again within RECOVERY_PERIODS of sim time after `first_ns` (the
    restarted node's first message)."""
    first = h.answered_after(first_ns - 1, start=start)
    assert first - first_ns <= RECOVERY_PERIODS * PERIOD_NS, (first / 1e9, first_ns / 1e9)


def test_dead_perception_holds_do_not_answer_then_restart_recovers(stack) -> None:
    """Item 6: with perception dead, the policy's holds (stamped with the clock) never advance
    the lockstep simulator; /grasp/step periods hold the wrist (watchdog). Then perception is
    restarted: latched object info and layout reach it, the stack recovers by itself."""
    from std_srvs.srv import Trigger  # noqa: F401 - the StackClient calls it

    s, client, h = stack
    s.stop("perception_node")
    periods0 = fresh_stats(client, "sim_node")["periods"]
    for _ in range(12):  # the clock moves on, so the policy holds
        assert client.call(contract.SRV_STEP).success
    st = fresh_stats(client, "sim_node")
    time.sleep(1.0)  # a lockstep simulator advanced only by the 12 steps, not by the holds
    st = fresh_stats(client, "sim_node")
    assert st["periods"] == periods0 + 12, (periods0, st)
    assert st["watchdog_holds"] >= 12 - ANSWER_PERIODS, st
    assert fresh_stats(client, "policy_node")["hold_commands"] >= 1
    st = fresh_stats(client, "sim_node")
    assert st["hold_commands"] >= 1, st
    # a second, foreign latched object info (an episode start 1e6 s ahead) is there when the
    # new perception joins: it must still get the simulator's own
    from std_msgs.msg import String

    foreign = client.node.create_publisher(String, services.OBJECT_INFO, qos.LATCHED_QOS)
    info = dict(client.info, episode=-1, reset_ns=h.sim_ns() + 10**15)
    foreign.publish(String(data=json.dumps(info)))
    try:
        n_obs = len(h.observations)
        s.children["perception_node"] = s.start("perception_node")
        first = h.wait(
            lambda: h.observations[n_obs] if len(h.observations) > n_obs else None, "obs"
        )
        _recovers(h, first)
    finally:
        client.node.destroy_publisher(foreign)
    s.alive()


def test_dead_policy_lockstep_watchdog_then_restart_recovers(stack) -> None:
    """Item 5 (lockstep): the policy killed while it drives the wrist, 50 /grasp/step calls:
    the wrist stops within one watchdog period and stays (the fingers where they are), every
    held period counted. Then the policy is restarted and the stack recovers by itself."""
    s, client, h = stack
    client.reset(object="cube", x=0.4, y=0.1, seed=2)  # the scripted policy drives towards it
    h.answered_after(h.sim_ns(), 3)
    s.stop("policy_node")
    holds0 = fresh_stats(client, "sim_node")["watchdog_holds"]
    poses = []
    for k in range(50):
        assert client.call(contract.SRV_STEP).success
        if k in (ANSWER_PERIODS + 1, 49):
            t = h.sim_ns()
            poses.append(h.wait(lambda t=t: next((p for p in h.palm if p[0] >= t), None), "pose"))
    moved = np.abs(poses[1][1] - poses[0][1])
    assert moved[:3].max() < 2e-3 and moved[3] < 5e-3, moved  # m, rad over 44 periods
    st = fresh_stats(client, "sim_node")
    assert st["watchdog_holds"] - holds0 >= 50 - ANSWER_PERIODS, st
    n = len(h.commands)
    s.children["policy_node"] = s.start("policy_node")
    h.wait(lambda: len(h.commands) > n, "a command of the restarted policy")
    first = min(ns for ns, _ in list(h.commands.items())[n:])
    _recovers(h, first)
    assert "holding: no observation for" not in "\n".join(s.children["policy_node"].tail)
    s.alive()


def test_restarted_simulator_clock_is_followed(stack) -> None:
    """Item 3: the simulator restarted (its clock starts again at 0): perception and policy
    follow its new timeline by themselves."""
    s, client, h = stack
    t_old = h.sim_ns()
    assert t_old > 1e9
    restarts = {
        n: count(client, n, "timeline_restarts") for n in ("perception_node", "policy_node")
    }
    s.stop("sim_node")
    with h.cond:  # the new timeline's stamps repeat the old one's
        h.commands.clear()
        n = len(h.contacts)
    s.children["sim_node"] = s.start("sim_node")
    first = h.wait(
        lambda: next((c for c in h.contacts[n:] if c < t_old), None), "the new simulator's clock"
    )
    _recovers(h, first, start=n)
    for node, r in restarts.items():
        deadline = time.monotonic() + GUARD_S
        while count(client, node, "timeline_restarts") <= r:
            assert time.monotonic() < deadline, client.stats.get(node)
            time.sleep(0.1)
    s.alive()


def test_refusals_are_counted_and_health_is_on_diagnostics(stack) -> None:
    """Item 10: service refusals are counted on ~/stats; each node reports on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from grasp_msgs_py import nodekit

    s, client, h = stack
    seen: dict[str, int] = {}
    client.node.create_subscription(
        DiagnosticArray,
        nodekit.DIAGNOSTICS,
        lambda m: seen.update({st.name: st.level for st in m.status}),
        qos.STATE_QOS,
    )
    before = (client.stats.get("sim_node") or {}).get("refused", {}).get(contract.SRV_RESET, 0)
    ok, reason = client.request(contract.SRV_RESET, x=5.0, y=0.0)
    assert not ok and "x=5 is outside" in reason
    deadline = time.monotonic() + GUARD_S
    while (client.stats.get("sim_node") or {}).get("refused", {}).get(
        contract.SRV_RESET, 0
    ) <= before:
        assert time.monotonic() < deadline, client.stats.get("sim_node")
        time.sleep(0.1)
    want = {"/sim_node", "/perception_node", "/policy_node"}
    while not want <= set(seen):
        assert time.monotonic() < deadline, f"/diagnostics lacks {want - set(seen)}"
        time.sleep(0.1)
    h.keeps_answering(h.sim_ns())
    s.alive()
