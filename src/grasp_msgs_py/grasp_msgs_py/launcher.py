"""grasp_launch: start the three nodes as processes, run a scenario, stop them all cleanly.

    grasp_launch --headless --scenario demo                  # the main job (< 1 min)
    grasp_launch --headless --scenario demo --policy scripted --motion slide --test shake
    grasp_launch --scenario none                             # just run the stack; Ctrl-C stops
    grasp_launch --set sim_node:real_time_factor:=2.0 --free-running ...

What it does (ros2 launch is not available from the ROS wheels; launch/grasp_stack.launch.py is
the same for full ROS installs):
1. starts sim_node, perception_node and policy_node, each as its own process (the console
   scripts) with `--ros-args --params-file config/stack.yaml` plus the overrides, on one ROS
   domain, localhost only (contract.ros_env), in the repository root (relative model paths);
   their output is shown line by line, prefixed with the node's name;
2. waits for the nodes and services, runs the scenario through the services:
   `demo`: reset (a carried or sliding object), grasp, a push injected mid-way through
   /grasp/disturb, a re-grasp, then the lift (or shake) test through /grasp/lift_test, and
   prints the timeline and the result; `none`: waits until Ctrl-C;
3. stops the nodes: SIGINT, then SIGTERM after --stop-timeout s, then SIGKILL.

Exit code: 0 the scenario succeeded (demo: the lift test passed) and every node stopped
cleanly; 1 the scenario ran but failed (e.g. the object was dropped); 2 the stack failed (a
node did not start or died, a service timed out, a node exited with an error); 130 Ctrl-C
(143 SIGTERM).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from grasp_msgs_py import contract, services

NODES = (  # (label, package, executable = node name)
    ("sim", "grasp_sim_node", "sim_node"),
    ("perception", "grasp_perception_node", "perception_node"),
    ("policy", "grasp_policy_node", "policy_node"),
)
DEFAULT_MODEL = "models/ppo_grasp"
EXIT_OK, EXIT_FAILED, EXIT_STACK, EXIT_INTERRUPTED = 0, 1, 2, 130


class StackError(RuntimeError):
    """The stack itself failed (exit code 2)."""


# --- files -----------------------------------------------------------------------------------
def repo_root() -> Path | None:
    """The source checkout this module lives in (src/grasp_msgs_py/grasp_msgs_py/launcher.py),
    if it is one."""
    root = Path(__file__).resolve().parents[3]
    return root if (root / "config" / "stack.yaml").is_file() else None


def default_params_file() -> Path:
    """config/stack.yaml of the working directory or of the checkout, else the installed one."""
    for base in (Path.cwd(), repo_root()):
        if base is not None and (base / "config" / "stack.yaml").is_file():
            return (base / "config" / "stack.yaml").resolve()
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("grasp_msgs_py")) / "config" / "stack.yaml"
        if path.is_file():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    raise StackError("no parameter file: config/stack.yaml not found (pass --params-file)")


def find_executable(package: str, name: str) -> str:
    """A node's console script: next to this Python (the venv), on PATH, or lib/<package>/."""
    here = Path(sys.executable).parent / name
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    found = shutil.which(name)
    if found:
        return found
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        cand = Path(prefix) / "lib" / package / name
        if prefix and cand.is_file():
            return str(cand)
    raise StackError(f"executable {name} of {package} not found (run scripts/setup.sh)")


# --- child processes -------------------------------------------------------------------------
_COLOURS = {"sim": "36", "perception": "35", "policy": "33", "rviz": "34"}


class Child:
    """One node process: its output is read by a thread and printed with a prefix."""

    def __init__(
        self,
        label: str,
        cmd: list[str],
        env: dict[str, str],
        cwd: Path,
        echo: Callable[[str], None],
        keep: int | None = 40,
    ) -> None:
        self.label = label
        self.cmd = cmd
        self.tail: deque[str] = deque(maxlen=keep)  # the last `keep` lines (None: all)
        # own process group: a terminal's Ctrl-C reaches the launcher only, which then stops
        # the nodes in order
        self.proc = subprocess.Popen(
            cmd,
            env=env,
            cwd=str(cwd),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._echo = echo
        self._reader = threading.Thread(target=self._read, name=f"log-{label}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            self._echo(line)

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def join_output(self, timeout: float = 2.0) -> None:
        self._reader.join(timeout=timeout)


def namespace_args(namespace: str | None) -> list[str]:
    """--ros-args remappings that start a node in `namespace` (e.g. "/robot1"): its relative
    topics and services move there, and so does /clock (rclpy's TimeSource subscribes to the
    absolute "/clock", so two simulators' clocks must be remapped apart)."""
    ns = normalize_namespace(namespace)
    if not ns:
        return []
    return ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]


def namespaced_params_file(params_file: Path, namespace: str | None) -> Path:
    """`params_file` with its node keys (`sim_node:`) made fully qualified for `namespace`
    (`/robot1/sim_node:`): a plain key matches the node in the root namespace only. The copy is
    written next to the system's temporary files; the root namespace gets the file itself."""
    import tempfile

    import yaml

    ns = normalize_namespace(namespace)
    if not ns:
        return params_file
    doc = yaml.safe_load(Path(params_file).read_text()) or {}
    out = {(k if str(k).startswith("/") else f"{ns}/{k}"): v for k, v in doc.items()}
    tag = ns.strip("/").replace("/", "_")
    fd, path = tempfile.mkstemp(prefix=f"grasp_params_{tag}_", suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(out, f)
    return Path(path)


def normalize_namespace(namespace: str | None) -> str:
    """ "" for the root namespace, else "/name" without a trailing slash."""
    ns = (namespace or "").strip().rstrip("/")
    if ns and not ns.startswith("/"):
        ns = "/" + ns
    return ns


def start_node(
    executable: str,
    domain_id: int,
    params_file: Path | None = None,
    overrides: Sequence[str] = (),
    echo: Callable[[str], None] | None = None,
    cwd: Path | None = None,
    keep: int | None = 40,
    namespace: str | None = None,
) -> Child:
    """One of NODES as a child process on `domain_id` (localhost only), with the parameter
    file and `NAME:=VALUE` overrides, in `namespace` (default: the root); its output goes to
    `echo` (default: dropped) and is kept in `Child.tail`."""
    package = {exe: pkg for _, pkg, exe in NODES}[executable]
    label = {exe: lab for lab, _, exe in NODES}[executable]
    cmd = [find_executable(package, executable), "--ros-args"]
    if params_file is not None:
        cmd += ["--params-file", str(namespaced_params_file(params_file, namespace))]
    for kv in overrides:
        cmd += ["-p", kv]
    cmd += namespace_args(namespace)
    env = contract.ros_env(domain_id)
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    return Child(label, cmd, env, cwd or repo_root() or Path.cwd(), echo or (lambda _: None), keep)


def stop_children(children: Sequence[Child], timeout: float, log: Callable[[str], None]) -> None:
    """SIGINT all, then SIGTERM the ones still running after `timeout`, then SIGKILL."""
    for sig, name in (
        (signal.SIGINT, "SIGINT"),
        (signal.SIGTERM, "SIGTERM"),
        (signal.SIGKILL, "SIGKILL"),
    ):
        alive = [c for c in children if c.returncode is None]
        if not alive:
            break
        if sig != signal.SIGINT:
            log(f"{', '.join(c.label for c in alive)} still running: sending {name}")
        for c in alive:
            c.signal(sig)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(c.returncode is None for c in alive):
            time.sleep(0.05)
    for c in children:
        c.join_output()


# --- the ROS client side of a scenario -------------------------------------------------------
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
        import json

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
            self.events.append(Event(float(d.get("t", t)), _describe_disturbance(d)))
        for key, what in (("self_collision", "self-collision"), ("ground", "hand on the ground")):
            if doc.get(key) and not (same and prev.get(key)):
                self.events.append(Event(t, what))

    def _on_info(self, msg: Any) -> None:
        import json

        try:
            with self._lock:
                self.info = json.loads(msg.data)
        except ValueError:
            pass

    def _on_stats(self, node: str, msg: Any) -> None:
        import json

        try:
            with self._lock:
                self.stats[node] = json.loads(msg.data)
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
            self.events = [Event(0.0, _describe_start(out))]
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


def _describe_start(info: dict) -> str:
    o = info["object"]
    s = f"reset: {o['name']} ({o['mass'] * 1000:.0f} g) at ({info['x']:.3f}, {info['y']:.3f}) m"
    if info.get("initial_state", "normal") != "normal":
        s += f", {info['initial_state']}"
    if info.get("velocity"):
        vx, vy = info["velocity"]
        s += f", {info['motion']} at {math.hypot(vx, vy):.2f} m/s"
    return s


def _describe_disturbance(out: dict) -> str:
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


# --- scenarios -------------------------------------------------------------------------------
@dataclass
class DemoOptions:
    """The demo's episode; the defaults are the trial runner's reactive task (a 1.25 m/s push
    once the hand is within 2 cm, fired by the simulator) on a carried cube, a seed that the
    scripted baseline and the shipped policy both recover from (not every seed is:
    scripts/stack_push_sweep.py measures the rate)."""

    object: str = "cube"
    motion: str = "carried"
    seed: int = 2
    push_speed: float = 1.25  # m/s (grasp_sim_node.reactive.REACTIVE_SPEED)
    push_angle: float = 90.0  # deg in the palm frame: 0 = along the approach, 90 = to finger 3
    push_distance: float = 0.02  # m: push once the hand-object distance is below (reactive.py)
    push_after: float = 4.0  # s of sim time: push then at the latest
    episode_s: float = 8.0  # the interaction's length (as in training)
    settle_s: float = 0.5  # after a secured re-grasp, hold this long before lifting
    test: str = "lift"
    x: float | None = None
    y: float | None = None


def run_demo(
    client: StackClient,
    opt: DemoOptions,
    say: Callable[[str], None],
    alive: Callable[[], None] | None = None,
) -> dict:
    """Reset, grasp, push mid-way, re-grasp, lift; returns a summary dict (see `success`)."""
    wall0 = time.monotonic()
    args: dict[str, Any] = {"object": opt.object, "motion": opt.motion, "seed": opt.seed}
    if opt.x is not None:
        args.update(x=opt.x, y=opt.y)
    info = client.reset(**args)
    say(_describe_start(info))
    ep = info["episode"]

    def this_episode(c: dict) -> bool:
        return c.get("episode") == ep

    # armed in the simulator, which fires it at the end of the first control period with the
    # hand within push_distance (the trial runner's reactive trigger), whatever this client's
    # timing; horizontal, at push_angle in the palm frame (x = the approach direction)
    ang = math.radians(opt.push_angle)
    client.disturb(
        kind="push",
        vector=[opt.push_speed * math.cos(ang), opt.push_speed * math.sin(ang), 0.0],
        frame="palm",
        within=opt.push_distance,
        latest=opt.push_after,
    )
    c = client.wait_for(
        lambda c: this_episode(c) and (c.get("disturbance") is not None or c.get("finished")),
        120.0,
        alive,
    )
    if c is None:
        raise StackError("the episode does not advance (no /grasp/contact_state)")
    out = c.get("disturbance")
    if out is None:
        raise StackError("the episode finished before the armed push fired")
    say(
        f"t = {out['t']:.2f} s: {_describe_disturbance(out)} (hand-object distance "
        f"{out['distance'] * 100:.1f} cm)"
    )
    pushed_t = out["t"]
    secured = client.wait_for(
        lambda c: (
            this_episode(c)
            and (
                (
                    c.get("secured")
                    and c.get("secured_at") is not None
                    and c["secured_at"] >= pushed_t
                    and c["t"] >= c["secured_at"] + opt.settle_s
                )
                or c["t"] >= opt.episode_s
            )
        ),
        120.0,
        alive,
    )
    if secured is None:
        raise StackError("the episode does not advance (no /grasp/contact_state)")
    if secured.get("secured"):
        say(
            f"t = {secured['t']:.2f} s: re-grasp secured {secured['secured_at'] - pushed_t:.2f} s "
            "after the push: lift test"
        )
    elif secured.get("secured_at") is not None and secured["secured_at"] >= pushed_t:
        sa = secured["secured_at"]
        say(
            f"t = {secured['t']:.2f} s: re-grasp secured at {sa:.2f} s ({sa - pushed_t:.2f} s "
            f"after the push) but not held still for {opt.settle_s:g} s since: lift test at the "
            "interaction's end"
        )
    else:
        say(
            f"t = {secured['t']:.2f} s: no secured grasp after the push within "
            f"{opt.episode_s:g} s: lift test anyway"
        )
    res = client.lift_test(test=opt.test, seed=opt.seed)
    wall = time.monotonic() - wall0
    return {
        "info": info,
        "push": out,
        "lift": res,
        "wall_s": wall,
        "sim_s": res["interaction_s"] + 10.0,
        "success": bool(res["success"]),
        "timeline": [(e.t, e.what) for e in client.timeline()],
    }


def print_summary(summary: dict, say: Callable[[str], None]) -> None:
    lift = summary["lift"]
    say("timeline (sim time since the reset):")
    for t, what in summary["timeline"]:
        say(f"  {t:6.2f} s  {what}")
    rec = lift.get("recovery_time")
    say(
        f"{lift['test']} test: {'SUCCESS' if lift['success'] else 'FAILED'} ({lift['reason']}): "
        f"held {lift['time_held']:.2f} s, clearance {lift['clearance'] * 100:.1f} cm"
        + (f", recovered {rec:.2f} s after the push" if rec is not None else "")
    )
    lift_wall = float(lift.get("wall_s") or 0.0)
    inter_wall = max(summary["wall_s"] - lift_wall, 1e-9)
    rtf = lift["interaction_s"] / inter_wall
    say(
        f"took {summary['wall_s']:.1f} s wall: {lift['interaction_s']:.2f} s of interaction "
        f"(sim time) in {inter_wall:.1f} s (real-time factor {rtf:.1f}), then the "
        f"{lift['test']} test's 10 s in {lift_wall:.1f} s"
    )


# --- command line ----------------------------------------------------------------------------
def _parse_set(values: Sequence[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {exe: [] for _, _, exe in NODES}
    for v in values:
        node, sep, rest = v.partition(":")
        if not sep or ":=" not in rest or node not in out:
            raise SystemExit(
                f"grasp_launch: --set {v!r}: expected NODE:NAME:=VALUE with NODE one "
                f"of {', '.join(out)}"
            )
        out[node].append(rest)
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="grasp_launch",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--headless",
        action="store_true",
        help="no GUI (otherwise rviz2 is started too when it is installed)",
    )
    ap.add_argument("--scenario", choices=("demo", "none"), default="demo")
    ap.add_argument(
        "--policy",
        choices=("auto", "learned", "scripted"),
        default="auto",
        help="auto: the learned policy when --model-dir holds one, else scripted",
    )
    ap.add_argument("--model-dir", default=DEFAULT_MODEL)
    ap.add_argument("--params-file", type=Path, default=None, help="default: config/stack.yaml")
    ap.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID of the stack (default: $ROS_DOMAIN_ID or 0)",
    )
    ap.add_argument(
        "--namespace",
        default="",
        help="run the stack in this namespace (e.g. /robot1): its topics, services and /clock "
        "move there, so two stacks run side by side on one domain",
    )
    ap.add_argument("--object", default="cube")
    ap.add_argument("--motion", choices=("carried", "slide"), default="carried")
    ap.add_argument("--seed", type=int, default=DemoOptions.seed)
    ap.add_argument(
        "--push-speed", type=float, default=DemoOptions.push_speed, help="m/s of the mid-way push"
    )
    ap.add_argument(
        "--push-angle",
        type=float,
        default=DemoOptions.push_angle,
        help="direction of the push in the palm frame (deg; 90 = towards finger 3)",
    )
    ap.add_argument("--test", choices=("lift", "shake"), default="lift")
    ap.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        help="sim_node real_time_factor (a cap in lockstep; 0 = unlimited)",
    )
    ap.add_argument(
        "--free-running",
        action="store_true",
        help="sim_node without lockstep (paced by the real-time factor only)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="a parameter override, e.g. sim_node:real_time_factor:=2.0",
    )
    ap.add_argument("--start-timeout", type=float, default=90.0)
    ap.add_argument("--stop-timeout", type=float, default=5.0)
    ap.add_argument("--quiet-nodes", action="store_true", help="do not show the nodes' output")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    overrides = _parse_set(args.set)
    out_lock = threading.Lock()
    tty = sys.stdout.isatty()

    def echo(label: str) -> Callable[[str], None]:
        pre = f"[{label}] "
        if tty:
            pre = f"\033[{_COLOURS.get(label, '0')}m{pre}\033[0m"

        def f(line: str) -> None:
            if args.quiet_nodes and label != "launch":
                return
            with out_lock:
                print(pre + line, flush=True)

        return f

    say = echo("launch")
    if args.quiet_nodes:

        def say(line: str) -> None:  # noqa: F811 - the launcher's own lines always show
            with out_lock:
                print("[launch] " + line, flush=True)

    try:
        params = (args.params_file or default_params_file()).resolve()
        if not params.is_file():
            raise StackError(f"parameter file {params} not found")
    except StackError as e:
        say(f"ERROR: {e}")
        return EXIT_STACK
    cwd = params.parent.parent if params.parent.name == "config" else Path.cwd()
    model_dir = Path(args.model_dir)
    if not model_dir.is_absolute():
        model_dir = (cwd / model_dir).resolve()
    policy = args.policy
    if policy == "auto":
        policy = "learned" if (model_dir / "policy.json").is_file() else "scripted"
        if policy == "scripted":
            say(
                f"no learned model in {model_dir}: using the scripted baseline "
                "(--policy learned to insist)"
            )
    node_args = {exe: [] for _, _, exe in NODES}
    node_args["policy_node"] += [f"policy:={policy}", f"model_dir:={model_dir}"]
    if args.real_time_factor is not None:
        node_args["sim_node"].append(f"real_time_factor:={args.real_time_factor}")
    if args.free_running:
        node_args["sim_node"] += ["lockstep:=false", "lockstep_on_command:=false"]
    node_args["sim_node"].append(f"object:={args.object}")
    for exe, extra in overrides.items():
        node_args[exe] += extra

    domain = (
        args.domain_id
        if args.domain_id is not None
        else int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    )
    try:
        env = contract.ros_env(domain)
    except ValueError as e:
        say(f"ERROR: {e}")
        return EXIT_STACK
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "1" if tty else "0")
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "1"  # line-buffered node logs
    env["PYTHONUNBUFFERED"] = "1"

    children: list[Child] = []
    interrupted = threading.Event()

    got_signal: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        if not got_signal:  # a second Ctrl-C while stopping must not cut the stop short
            got_signal.append(signum)
            interrupted.set()
            raise KeyboardInterrupt

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    client: StackClient | None = None
    rc = EXIT_OK
    try:
        say(f"ROS domain {domain} (localhost), parameters {params}, policy {policy}")
        node_params = namespaced_params_file(params, args.namespace)
        for label, pkg, exe in NODES:
            cmd = [find_executable(pkg, exe), "--ros-args", "--params-file", str(node_params)]
            for kv in node_args[exe]:
                cmd += ["-p", kv]
            cmd += namespace_args(args.namespace)
            children.append(Child(label, cmd, env, cwd, echo(label)))
        if not args.headless:
            rviz = shutil.which("rviz2")
            if rviz:
                children.append(Child("rviz", [rviz], env, cwd, echo("rviz")))
            else:
                say("rviz2 is not installed: running headless")

        def alive() -> None:
            for c in children[:3]:
                if c.returncode is not None:
                    raise StackError(
                        f"{c.label} exited with code {c.returncode}:\n    "
                        + "\n    ".join(list(c.tail)[-8:])
                    )

        contract.apply_ros_env(domain)
        client = StackClient(domain_id=domain, namespace=args.namespace)
        client.wait_ready(args.start_timeout, alive)
        say("stack up: " + ", ".join(f"{c.label} (pid {c.proc.pid})" for c in children))
        if args.scenario == "demo":
            opt = DemoOptions(
                object=args.object,
                motion=args.motion,
                seed=args.seed,
                push_speed=args.push_speed,
                push_angle=args.push_angle,
                test=args.test,
            )
            summary = run_demo(client, opt, say, alive)
            print_summary(summary, say)
            rc = EXIT_OK if summary["success"] else EXIT_FAILED
        else:
            say("running; Ctrl-C stops the stack")
            while True:
                alive()
                time.sleep(0.2)
    except KeyboardInterrupt:
        say("interrupted: stopping the stack")
        rc = 128 + (got_signal[0] if got_signal else signal.SIGINT)  # 130 Ctrl-C, 143 SIGTERM
    except StackError as e:
        say(f"ERROR: {e}")
        rc = EXIT_STACK
    finally:
        if client is not None:
            try:
                client.close()
            except Exception:  # noqa: BLE001 - closing must not hide the result
                pass
        stop_children(children, args.stop_timeout, say)  # (a repeated Ctrl-C is ignored)
        for s, h in old.items():
            signal.signal(s, h)
        bad = [c for c in children[:3] if c.returncode not in (0, None)]
        for c in bad:
            say(f"{c.label} exited with code {c.returncode}")
        if bad and rc in (EXIT_OK, EXIT_FAILED):
            rc = EXIT_STACK
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
