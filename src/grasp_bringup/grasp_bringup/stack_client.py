"""StackClient: a ROS node in the caller's process that drives a running stack through its
services and watches its state topics (grasp_launch's scenarios, the node tests, the soak)."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from grasp_bringup.processes import NODES, StackError, normalize_namespace
from grasp_msgs_py import contract, services


@dataclass
class Event:
    t: float  # s since the episode started (sim time)
    what: str


@dataclass
class StackClient:
    """A ROS node in this process that drives the stack through its services and watches
    /grasp/contact_state and /grasp/object_info (used by the launcher's
    scenarios and by the tests). Call `close()` when done."""

    domain_id: int | None = None
    name: str = "grasp_launch"
    namespace: str = ""  # the stack's namespace ("" = the root), e.g. "/robot1"
    contact: dict | None = None
    info: dict | None = None
    events: list[Event] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    stats_received: dict = field(default_factory=dict)  # node -> ~/stats reports seen
    handles_lost: int = 0  # wait sets that met an entity destroyed meanwhile (see _spin)

    def __post_init__(self) -> None:
        import rclpy
        from rcl_interfaces.srv import SetParameters
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from grasp_msgs_py import qos

        self._lock = threading.Lock()
        self._closing = False
        self._touched = False
        self.namespace = normalize_namespace(self.namespace)
        self.context = Context()
        rclpy.init(
            context=self.context,
            domain_id=self.domain_id,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node(
            self.name, namespace=self.namespace or None, context=self.context
        )
        r = self.topic
        self._clients = {
            contract.SRV_RESET: self.node.create_client(SetParameters, r(contract.SRV_RESET)),
            contract.SRV_DISTURB: self.node.create_client(SetParameters, r(contract.SRV_DISTURB)),
            contract.SRV_LIFT_TEST: self.node.create_client(
                SetParameters, r(contract.SRV_LIFT_TEST)
            ),
            contract.SRV_STEP: self.node.create_client(Trigger, r(contract.SRV_STEP)),
        }
        self.node.create_subscription(
            String, r(services.CONTACT_STATE), self._on_contact, qos.STATE_QOS
        )
        self.node.create_subscription(
            String, r(services.OBJECT_INFO), self._on_info, qos.LATCHED_SUB_QOS
        )
        for _, _, exe in NODES:
            self.node.create_subscription(
                String, r(f"/{exe}/stats"), lambda m, n=exe: self._on_stats(n, m), qos.STATE_QOS
            )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="stack-client", daemon=True)
        self._thread.start()

    def topic(self, name: str) -> str:
        """The contract's (root namespace) name in this client's stack namespace."""
        return name if name == "/clock" or not self.namespace else self.namespace + name

    def _spin(self) -> None:
        """Spin until shutdown. A publisher or subscription that the caller's thread destroys
        while this thread builds its wait set raises InvalidHandle here (rclpy entities are not
        thread-safe); the entity is gone and the next wait set leaves it out, so spinning goes
        on: a dead spin thread would silence every topic and service of the client."""
        from rclpy._rclpy_pybind11 import InvalidHandle
        from rclpy.executors import ExternalShutdownException

        while self.context.ok() and not self._closing:
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                return
            except InvalidHandle:
                self.handles_lost += 1

    def _on_contact(self, msg: Any) -> None:

        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        with self._lock:
            prev = self.contact
            self.contact = doc
            if self.info is not None and doc.get("episode") == self.info.get("episode"):
                self._note_changes(prev, doc)

    def _note_changes(self, prev: dict | None, doc: dict) -> None:
        same = prev is not None and prev.get("episode") == doc.get("episode")
        t = float(doc.get("t", 0.0))
        if doc.get("links", 0) > 0 and not self._touched:
            self._touched = True
            self.events.append(Event(t, f"first contact ({doc['links']} link(s))"))
        if doc.get("secured") and not (same and prev.get("secured")):
            self.events.append(
                Event(t, "grasp secured (inner contacts held 0.3 s, object at rest in the hand)")
            )
        elif same and prev.get("secured") and not doc.get("secured"):
            self.events.append(Event(t, "grasp no longer secured"))
        if doc.get("disturbances", 0) > (prev.get("disturbances", 0) if same else 0):
            d = doc.get("disturbance") or {}
            self.events.append(Event(float(d.get("t", t)), describe_disturbance(d)))
        for key, what in (("self_collision", "self-collision"), ("ground", "hand on the ground")):
            if doc.get(key) and not (same and prev.get(key)):
                self.events.append(Event(t, what))

    def _on_info(self, msg: Any) -> None:

        try:
            with self._lock:
                self.info = json.loads(msg.data)
        except ValueError:
            pass

    def _on_stats(self, node: str, msg: Any) -> None:
        try:
            with self._lock:
                self.stats[node] = json.loads(msg.data)
                self.stats_received[node] = self.stats_received.get(node, 0) + 1
        except ValueError:
            pass

    # -- calls
    def wait_ready(
        self,
        timeout: float,
        alive: Callable[[], None] | None = None,
        nodes: Sequence[str] | None = None,
    ) -> None:
        """Until the nodes are in the graph, every service has a server and the pipeline's
        topics have their publishers and subscribers (so that no first message is lost)."""
        nodes = [exe for _, _, exe in NODES] if nodes is None else list(nodes)
        n = self.node
        links = {  # topic: (publisher node, subscriber node)
            contract.CAMERA_POINTS[0]: ("sim_node", "perception_node"),
            contract.CAMERA_POINTS[1]: ("sim_node", "perception_node"),
            contract.JOINT_STATES: ("sim_node", "perception_node"),
            services.OBJECT_INFO: ("sim_node", "perception_node"),
            contract.OBSERVATION: ("perception_node", "policy_node"),
            contract.COMMAND: ("policy_node", "sim_node"),
        }
        deadline = time.monotonic() + timeout
        while True:
            names = {
                nm for nm, ns in n.get_node_names_and_namespaces() if ns == (self.namespace or "/")
            }
            missing = [exe for exe in nodes if exe not in names]
            if "sim_node" in nodes:
                missing += [s for s, c in self._clients.items() if not c.service_is_ready()]
            for topic, (pub, sub) in links.items():
                if pub in nodes and sub in nodes:
                    t = self.topic(topic)
                    pubs = {i.node_name for i in n.get_publishers_info_by_topic(t)}
                    subs = {i.node_name for i in n.get_subscriptions_info_by_topic(t)}
                    if pub not in pubs or sub not in subs:
                        missing.append(f"{topic} ({pub} -> {sub})")
            if not missing:
                return
            if alive is not None:
                alive()
            if time.monotonic() > deadline:
                raise StackError(f"not ready after {timeout:g} s: waiting for {missing}")
            time.sleep(0.1)

    def call(self, service: str, args: dict | None = None, timeout: float = 30.0) -> Any:
        """The response of a service (SetParameters: built from args; Trigger: no args)."""
        client = self._clients[service]
        if not client.wait_for_service(timeout_sec=timeout):
            raise StackError(f"service {service} is not available")
        if service == contract.SRV_STEP:
            from std_srvs.srv import Trigger

            request = Trigger.Request()
        else:
            request = services.make_request(args or {})
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            client.remove_pending_request(future)
            raise StackError(f"service {service} did not answer within {timeout:g} s")
        return future.result()

    def request(self, service: str, timeout: float = 30.0, **args: Any) -> tuple[bool, Any]:
        """(successful, result dict or reason) of a SetParameters-typed service."""
        return services.read_response(self.call(service, args, timeout))

    def reset(self, timeout: float = 60.0, **args: Any) -> dict:
        ok, out = self.request(contract.SRV_RESET, timeout, **args)
        if not ok:
            raise StackError(f"/grasp/reset refused: {out}")
        with self._lock:
            self.events = [Event(0.0, describe_start(out))]
            self._touched = False
        # the contact state of the reset instant (published before the answer) may be here
        # already: wait for it by its episode number
        if self.wait_for(lambda c: c.get("episode") == out["episode"], 30.0) is None:
            raise StackError(f"no {services.CONTACT_STATE} of episode {out['episode']}")
        return out

    def disturb(self, **args: Any) -> dict:
        """Apply (or, with `within`, arm) a disturbance; the timeline notes it when
        /grasp/contact_state reports it applied."""
        ok, out = self.request(contract.SRV_DISTURB, **args)
        if not ok:
            raise StackError(f"/grasp/disturb refused: {out}")
        return out

    def lift_test(self, test: str = "lift", seed: int = 0, timeout: float = 120.0) -> dict:
        ok, out = self.request(contract.SRV_LIFT_TEST, timeout, test=test, seed=seed)
        if not ok:
            raise StackError(f"/grasp/lift_test refused: {out}")
        with self._lock:
            held = "held" if out["success"] else f"failed ({out['reason']})"
            self.events.append(Event(float(out["interaction_s"]), f"{test} test: {held}"))
        return out

    def wait_for(
        self,
        predicate: Callable[[dict], bool],
        timeout: float,
        alive: Callable[[], None] | None = None,
    ) -> dict | None:
        """The first contact state (JSON of /grasp/contact_state) satisfying predicate, or
        None after `timeout` wall seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                doc = self.contact
            if doc is not None and predicate(doc):
                return doc
            if alive is not None:
                alive()
            time.sleep(0.01)
        return None

    def input_publishers(self, guard: float = 60.0) -> dict:
        """Publishers on the stack's input topics, as a foreign node would have them (the
        hostile tests and the soak inject through these): "clouds" (one per camera), "obs",
        "cmd", "layout", "info". Returned once the node that must get each stream has matched
        it: this client's own subscriptions count in a publisher's match count too, and a
        message sent before the match is lost (volatile durability)."""
        from sensor_msgs.msg import JointState, PointCloud2
        from std_msgs.msg import String

        from grasp_msgs_py import qos

        n, r = self.node, self.topic
        pubs = {
            "clouds": [
                n.create_publisher(PointCloud2, r(t), qos.SENSOR_QOS)
                for t in contract.CAMERA_POINTS
            ],
            "obs": n.create_publisher(JointState, r(contract.OBSERVATION), qos.OBSERVATION_QOS),
            "cmd": n.create_publisher(JointState, r(contract.COMMAND), qos.COMMAND_QOS),
            "layout": n.create_publisher(String, r(contract.OBSERVATION_LAYOUT), qos.LATCHED_QOS),
            "info": n.create_publisher(String, r(services.OBJECT_INFO), qos.LATCHED_QOS),
        }
        deadline = time.monotonic() + guard
        for p in [*pubs["clouds"], pubs["obs"], pubs["cmd"]]:
            infos = n.get_subscriptions_info_by_topic(p.topic_name)
            own = sum(i.node_name == n.get_name() for i in infos)
            while p.get_subscription_count() < own + 1:
                if time.monotonic() > deadline:
                    raise StackError(f"no node of the stack subscribes to {p.topic_name}")
                time.sleep(0.05)
        return pubs

    def destroy_publishers(self, pubs: dict) -> None:
        """Destroy what input_publishers() made."""
        for p in [*pubs["clouds"], pubs["obs"], pubs["cmd"], pubs["layout"], pubs["info"]]:
            self.node.destroy_publisher(p)

    def timeline(self) -> list[Event]:
        with self._lock:
            return sorted(self.events, key=lambda e: e.t)

    def close(self) -> None:
        import rclpy

        self._closing = True
        self._executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def describe_start(info: dict) -> str:
    o = info["object"]
    s = f"reset: {o['name']} ({o['mass'] * 1000:.0f} g) at ({info['x']:.3f}, {info['y']:.3f}) m"
    if info.get("initial_state", services.NORMAL) != services.NORMAL:
        s += f", {info['initial_state']}"
    if info.get("velocity"):
        vx, vy = info["velocity"]
        s += f", {info['motion']} at {math.hypot(vx, vy):.2f} m/s"
    return s


def describe_disturbance(out: dict) -> str:
    k = out["kind"]
    if k == "push":
        v = out["vector"]
        return (
            f"push: {math.sqrt(sum(x * x for x in v)):.2f} m/s towards ({v[0]:+.2f}, "
            f"{v[1]:+.2f}, {v[2]:+.2f})"
        )
    if k == "force":
        return f"force {out['vector']} N for {out['duration']:g} s"
    return f"teleport to {out['position']}"
