"""grasp_launch: start the three nodes as processes, run a scenario, stop them all cleanly.

    grasp_launch --headless --scenario demo                  # the main job (< 1 min)
    grasp_launch --headless --scenario demo --policy scripted --motion slide --test shake
    grasp_launch --scenario none                             # just run the stack; Ctrl-C stops
    grasp_launch --set sim_node:real_time_factor:=2.0 --free-running ...

What it does (ros2 launch is not available from the ROS wheels; the package's
launch/grasp_stack.launch.py is the same for full ROS installs):
1. starts sim_node, perception_node and policy_node, each as its own process (the console
   scripts) with `--ros-args --params-file src/grasp_bringup/config/stack.yaml` plus the
   overrides, on one ROS domain, localhost only (contract.ros_env), in the repository root
   (relative model paths);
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
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from grasp_bringup.demo import DemoOptions, print_summary, run_demo
from grasp_bringup.processes import (
    NODES,
    Child,
    StackError,
    default_params_file,
    find_executable,
    namespace_args,
    namespaced_params_file,
    repo_root,
    stop_children,
)
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, services

DEFAULT_MODEL = "models/ppo_grasp"
EXIT_OK, EXIT_FAILED, EXIT_STACK, EXIT_INTERRUPTED = 0, 1, 2, 130

_COLOURS = {"sim": "36", "perception": "35", "policy": "33", "rviz": "34"}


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
    ap.add_argument(
        "--params-file",
        type=Path,
        default=None,
        help="default: src/grasp_bringup/config/stack.yaml",
    )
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
    ap.add_argument(
        "--motion", choices=(services.CARRIED, services.SLIDE), default=DemoOptions.motion
    )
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
    cwd = repo_root() or Path.cwd()  # relative model paths: the checkout's, or the caller's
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
