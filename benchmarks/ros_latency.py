"""End-to-end latency of the node stack, beside bare rclpy relays of the same messages.

    python benchmarks/ros_latency.py [--seconds 10] [--domain-id 89] [--policy learned|scripted]

1. stack latency: the three nodes as processes, free-running at real time (25 Hz clouds,
   100 Hz joint states); an observer process records when each camera_1 cloud is published (its
   arrival at the observer, a fraction of a millisecond after publication for these sizes) and
   when the command answering it (same stamp) arrives: median and p99 of the difference;
2. bare rclpy: the same path without the work, in the same run: this process publishes two
   clouds of the measured size, a relay process (the perception stand-in) answers each pair with
   an observation-sized JointState, a second relay (the policy stand-in) answers that with a
   command-sized one; same QoS, same rate, same machine;
3. real-time factor: (a) lockstep on commands, uncapped: every cloud answered, as fast as the
   pipeline goes (sim s per wall s); (b) free-running at factors 1, 2, 4: the share of clouds
   that get their command back within one control period (40 ms of sim time).
Prints the ratios and the machine's load average (os.getloadavg()) before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "src" / "grasp_bringup" / "config" / "stack.yaml"


def _ros_setup(domain: int) -> None:
    from grasp_msgs_py import contract

    contract.apply_ros_env(domain)


# --- relays (run as child processes of this script) ------------------------------------------
def relay(role: str, domain: int) -> int:
    """perception: 2 clouds (same stamp) -> observation-sized JointState; policy: observation ->
    command-sized JointState. No computation: the cost of rclpy and DDS alone."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState, PointCloud2

    from grasp_msgs_py import contract, obs_layout, qos
    from grasp_msgs_py import convert as cv

    _ros_setup(domain)
    rclpy.init()
    node = rclpy.create_node(f"bare_{role}")
    if role == "perception":
        pub = node.create_publisher(JointState, contract.OBSERVATION, qos.OBSERVATION_QOS)
        seen: dict[int, int] = {}
        vec = np.zeros(obs_layout.SIZE)

        def on_cloud(msg: PointCloud2) -> None:
            ns = cv.stamp_to_ns(msg.header.stamp)
            seen[ns] = seen.get(ns, 0) + 1
            if seen[ns] == 2:
                del seen[ns]
                cv.msg_to_cloud(msg)  # parse like the node does (cheap numpy views)
                pub.publish(cv.obs_to_msg(vec, msg.header.stamp, obs_layout.VERSION))

        for t in contract.CAMERA_POINTS:
            node.create_subscription(PointCloud2, t, on_cloud, qos.SENSOR_QOS)
    else:
        pub = node.create_publisher(JointState, contract.COMMAND, qos.COMMAND_QOS)
        act = np.zeros(7)

        def on_obs(msg: JointState) -> None:
            pub.publish(cv.command_to_msg(act, msg.header.stamp))

        node.create_subscription(JointState, contract.OBSERVATION, on_obs, qos.OBSERVATION_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --- the observer ----------------------------------------------------------------------------
class Observer:
    """Wall arrival times of camera_1 clouds and of commands, by stamp."""

    def __init__(self, client) -> None:
        from sensor_msgs.msg import JointState, PointCloud2

        from grasp_msgs_py import contract, qos
        from grasp_msgs_py import convert as cv

        self.cv = cv
        self.lock = threading.Lock()
        self.cloud: dict[int, float] = {}
        self.cmd: dict[int, float] = {}
        self.sizes: list[int] = []
        n = client.node
        n.create_subscription(
            PointCloud2, contract.CAMERA_POINTS[0], self._on_cloud, qos.SENSOR_QOS
        )
        n.create_subscription(JointState, contract.COMMAND, self._on_cmd, qos.COMMAND_QOS)

    def _on_cloud(self, msg) -> None:
        t = time.perf_counter()
        with self.lock:
            self.cloud.setdefault(self.cv.stamp_to_ns(msg.header.stamp), t)
            self.sizes.append(msg.width * msg.height)

    def _on_cmd(self, msg) -> None:
        t = time.perf_counter()
        with self.lock:
            self.cmd.setdefault(self.cv.stamp_to_ns(msg.header.stamp), t)

    def clear(self) -> None:
        with self.lock:
            self.cloud.clear()
            self.cmd.clear()
            self.sizes.clear()

    def latencies(self) -> tuple[np.ndarray, int]:
        """(ms from cloud to its command, for the answered clouds), clouds seen."""
        with self.lock:
            lat = [self.cmd[k] - t for k, t in self.cloud.items() if k in self.cmd]
            return np.array(lat) * 1e3, len(self.cloud)


def _stats(ms: np.ndarray) -> str:
    if len(ms) == 0:
        return "no samples"
    return f"median {np.median(ms):6.2f} ms, p99 {np.percentile(ms, 99):6.2f} ms, n = {len(ms)}"


def set_rtf(client, value: float) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = client.node.create_client(SetParameters, "/sim_node/set_parameters")
    assert cli.wait_for_service(timeout_sec=10.0)
    done = threading.Event()
    fut = cli.call_async(
        SetParameters.Request(
            parameters=[Parameter("real_time_factor", value=float(value)).to_parameter_msg()]
        )
    )
    fut.add_done_callback(lambda _: done.set())
    assert done.wait(10.0) and fut.result().results[0].successful
    client.node.destroy_client(cli)


def run_stack(domain: int, seconds: float, overrides: dict) -> dict:
    from grasp_bringup.processes import start_node, stop_children
    from grasp_bringup.stack_client import StackClient

    out: dict = {}
    children = [start_node(exe, domain, PARAMS, ov, keep=200) for exe, ov in overrides.items()]
    client = StackClient(domain_id=domain, name="latency_bench")
    try:

        def alive() -> None:
            for c in children:
                if c.returncode is not None:
                    raise RuntimeError(f"{c.label} died:\n" + "\n".join(c.tail))

        client.wait_ready(90.0, alive)
        obs = Observer(client)
        # 1. latency, free-running at real time (a fresh episode every 3 s, so that the cube
        # stays in view: the clouds keep their size)
        obs.clear()
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            client.reset(object="cube", x=0.35, y=0.0, yaw=0.3, seed=1)
            time.sleep(min(3.0, max(0.0, t_end - time.monotonic())))
        ms, n = obs.latencies()
        out["latency_ms"] = ms
        out["clouds"] = n
        out["cloud_points"] = int(np.median(obs.sizes)) if obs.sizes else 0
        # 3b. free-running at higher factors: clouds answered within one control period
        out["answered"] = {}
        for rtf in (1.0, 2.0, 4.0):
            set_rtf(client, rtf)
            client.reset(object="cube", x=0.35, y=0.0, yaw=0.3, seed=1)
            time.sleep(0.5)
            obs.clear()
            time.sleep(min(seconds, 5.0))
            ms_r, n_r = obs.latencies()
            period_ms = 40.0 / rtf
            out["answered"][rtf] = (float(np.sum(ms_r < period_ms)) / max(n_r, 1), n_r)
        out["stats"] = dict(client.stats)
    finally:
        client.close()
        stop_children(children, 5.0, lambda s: None)
    return out


def run_lockstep(domain: int, seconds: float, overrides: dict) -> float:
    """Sim seconds per wall second with lockstep on commands, uncapped."""
    from grasp_bringup.processes import start_node, stop_children
    from grasp_bringup.stack_client import StackClient

    children = [start_node(exe, domain, PARAMS, ov, keep=200) for exe, ov in overrides.items()]
    client = StackClient(domain_id=domain, name="latency_bench_lockstep")
    try:
        client.wait_ready(90.0)
        client.reset(object="cube", x=0.35, y=0.0, yaw=0.3, seed=1)
        c0 = client.wait_for(lambda c: True, 10.0)
        w0 = time.monotonic()
        time.sleep(min(seconds, 5.0))
        c1 = client.wait_for(lambda c: True, 10.0)
        w1 = time.monotonic()
        return (c1["stamp"] - c0["stamp"]) / (w1 - w0)
    finally:
        client.close()
        stop_children(children, 5.0, lambda s: None)


def run_bare(domain: int, seconds: float, points: int) -> np.ndarray:
    """Latency through two bare relays with the stack's message sizes, at 25 Hz."""
    from sensor_msgs.msg import PointCloud2

    from grasp_bringup.stack_client import StackClient
    from grasp_msgs_py import contract, qos
    from grasp_msgs_py import convert as cv

    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "--relay", role, "--domain-id", str(domain)], env=env
        )
        for role in ("perception", "policy")
    ]
    client = StackClient(domain_id=domain, name="bare_bench")
    try:
        obs = Observer(client)
        pubs = [
            client.node.create_publisher(PointCloud2, t, qos.SENSOR_QOS)
            for t in contract.CAMERA_POINTS
        ]
        deadline = time.monotonic() + 30
        while client.node.count_publishers(contract.COMMAND) < 1 or any(
            p.get_subscription_count() < 1 for p in pubs
        ):
            if time.monotonic() > deadline:
                raise RuntimeError("bare relays did not come up")
            time.sleep(0.05)
        rng = np.random.default_rng(0)
        xyz = rng.uniform(0, 1, (max(points, 1), 3))
        rgb = np.zeros((len(xyz), 3), np.uint8)
        time.sleep(0.5)
        t_next = time.monotonic()
        k = 0
        while time.monotonic() - t_next < seconds + 1.0 and k < int(seconds * 25) + 25:
            stamp = cv.stamp_from_ns(1_000_000_000 + k * 40_000_000)
            for p in pubs:
                p.publish(cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, stamp))
            k += 1
            time.sleep(max(0.0, t_next + k * 0.04 - time.monotonic()))
        time.sleep(0.3)
        ms, _ = obs.latencies()
        return ms[25:]  # without the first second (discovery, warm-up)
    finally:
        client.close()
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:  # rclpy's shutdown can hang: the numbers are in
                print(
                    f"a bare relay did not stop within 10 s of SIGTERM: killed ({p.args[-3]})",
                    file=sys.stderr,
                )
                p.kill()
                p.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--domain-id", type=int, default=89)
    ap.add_argument("--relay", choices=("perception", "policy"), help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    ap.add_argument(
        "--policy",
        choices=("learned", "scripted"),
        default="learned",
        help="the policy node's policy (learned: models/ppo_grasp)",
    )
    args = ap.parse_args()
    if args.relay:
        return relay(args.relay, args.domain_id)
    model = Path(__file__).resolve().parents[1] / "models" / "ppo_grasp"
    if args.policy == "learned" and not (model / "policy.json").is_file():
        ap.error(f"--policy learned: no model in {model}; use --policy scripted")
    pol = [f"policy:={args.policy}", f"model_dir:={model}"]
    _ros_setup(args.domain_id)
    load0 = os.getloadavg()
    print(
        f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} ({os.cpu_count()} CPUs)"
    )
    free = {
        "sim_node": ["lockstep:=false", "lockstep_on_command:=false", "real_time_factor:=1.0"],
        "perception_node": [],
        "policy_node": pol,
    }
    res = run_stack(args.domain_id, args.seconds, free)
    bare = run_bare(args.domain_id, args.seconds, res["cloud_points"])
    lock = {"sim_node": ["real_time_factor:=0.0"], "perception_node": [], "policy_node": pol}
    rtf_lock = run_lockstep(args.domain_id, args.seconds, lock)
    load1 = os.getloadavg()

    stack_ms = res["latency_ms"]
    print(
        f"\ncloud (camera_1, {res['cloud_points']} points) -> command, free-running at real time:"
    )
    print(f"  stack:       {_stats(stack_ms)} ({len(stack_ms)}/{res['clouds']} clouds answered)")
    print(f"  bare rclpy:  {_stats(bare)}")
    if len(stack_ms) and len(bare):
        print(
            f"  ratio stack / bare: median {np.median(stack_ms) / np.median(bare):.1f}x, "
            f"p99 {np.percentile(stack_ms, 99) / np.percentile(bare, 99):.1f}x"
        )
    st = res["stats"]
    if "perception_node" in st:
        p = st["perception_node"]
        print(
            f"  perception core: median {p['process_ms_median']:.2f} ms per frame "
            f"(max {p['process_ms_max']:.2f})"
        )
    if "policy_node" in st:
        p = st["policy_node"]
        print(f"  policy ({args.policy}): median {p['infer_ms_median']:.3f} ms per observation")
    print("\nreal-time factor:")
    print(f"  lockstep on commands, uncapped (every cloud answered): {rtf_lock:.2f}")
    for rtf, (share, n) in res["answered"].items():
        print(
            f"  free-running at {rtf:g}x: {share * 100:5.1f} % of {n} clouds answered within "
            "one control period"
        )
    print(f"\nload average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "stack_ms": {
                        "median": float(np.median(stack_ms)),
                        "p99": float(np.percentile(stack_ms, 99)),
                    }
                    if len(stack_ms)
                    else None,
                    "bare_ms": {
                        "median": float(np.median(bare)),
                        "p99": float(np.percentile(bare, 99)),
                    }
                    if len(bare)
                    else None,
                    "rtf_lockstep": rtf_lock,
                    "answered": {str(k): v[0] for k, v in res["answered"].items()},
                    "load_before": load0,
                    "load_after": load1,
                    "cloud_points": res["cloud_points"],
                    "policy": args.policy,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
