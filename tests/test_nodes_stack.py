"""End to end: sim_node, perception_node and policy_node as separate processes (the shipped
grasp_bringup stack.yaml: lockstep on commands, uncapped here), driven through the services.

With the scripted baseline always; with the learned policy when models/ppo_grasp holds one
(skipped with the reason otherwise). Checked: the stack grasps the cube and the lift test via
/grasp/lift_test passes; a push injected through /grasp/disturb mid-grasp is followed by a
secured re-grasp (the trial runner's definition, reported by the simulator) and a passed lift;
the launcher's demo runs as the README's main job does; every node exits 0 on SIGINT.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_domain import set_ros_domain

from grasp_bringup.demo import DemoOptions, run_demo
from grasp_bringup.launcher import EXIT_OK
from grasp_bringup.processes import NODES, PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, frame_trace

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
MODEL = REPO / "models" / "ppo_grasp"
DOMAINS = {"scripted": 85, "learned": 86, "launcher": 87}
EPISODE_S = contract.EPISODE_S  # the interaction's length in training and in the trial runner
# The reactive scenario: a carried cube, pushed by the simulator once the hand is within 2 cm (the
# trial runner's trigger, grasp_sim_node.reactive), so the same scenario every run; its seed and
# push are the demo's, one that the scripted baseline and the shipped policy both recover from
# (a scenario, not a rate: docs/results.md measures the stack over many).
REACTIVE = DemoOptions()


@pytest.fixture(scope="module", params=["scripted", "learned"])
def stack(request, tmp_path_factory):
    policy = request.param
    if policy == "learned" and not (MODEL / "policy.json").is_file():
        pytest.skip(
            f"no learned model in {MODEL} (train one with grasp_train); the scripted "
            "variant of these tests always runs"
        )
    domain = DOMAINS[policy]
    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, domain)
        trace = tmp_path_factory.mktemp(f"trace_{policy}")
        overrides = {
            "sim_node": ["real_time_factor:=0.0"],
            "perception_node": [],
            "policy_node": [f"policy:={policy}", f"model_dir:={MODEL}"],
        }
        for ov in overrides.values():
            ov.append(f"trace_dir:={trace}")  # every node's per-frame events (frame_trace)
        children = [start_node(exe, domain, PARAMS, ov, keep=None) for exe, ov in overrides.items()]
        client = StackClient(domain_id=domain, name=f"stack_test_{policy}")

        def alive() -> None:
            for c in children:
                assert c.returncode is None, f"{c.label} died:\n" + "\n".join(c.tail)

        try:
            client.wait_ready(90.0, alive)
            yield client, children, alive, policy, trace
        finally:
            client.close()
            stop_children(children, 5.0, print)
    for c in children:
        assert c.returncode == 0, f"{c.label} exited with {c.returncode}:\n" + "\n".join(c.tail)


def _log(children) -> str:
    return "\n".join(line for c in children for line in list(c.tail)[-15:])


@pytest.mark.slow
def test_grasps_the_cube_and_lifts_it(stack) -> None:
    client, children, alive, *_ = stack
    # a placement both policies secure early (the learned one at 1.5 s). The earlier one (0.30,
    # 0.05, yaw 0.2) was borderline: on an AMD EPYC (AVX2) machine the same code that had passed
    # before left the learned policy's cube moving at 1.05 cm/s in the hand, just above the
    # secured grasp's 1 cm/s (floating-point results differ between machines)
    info = client.reset(object="cube", x=0.32, y=0.03, yaw=0.5, seed=1)
    ep = info["episode"]
    c = client.wait_for(
        lambda c: c["episode"] == ep and (c["secured"] or c["t"] >= EPISODE_S), 120.0, alive
    )
    assert c is not None, "the episode does not advance:\n" + _log(children)
    assert c["secured"], f"no secured grasp within {EPISODE_S:g} s: {c}\n" + _log(children)
    res = client.lift_test(test="lift")
    assert res["success"], res
    # secured before the lift: the grasp state flag may flicker while the policy keeps acting
    # (uncapped lockstep runs on between the report and the request), its first time stays
    assert res["clearance"] > 0.05 and res["first_secured_at"] is not None, res
    assert res["first_secured_at"] <= res["interaction_s"], res
    # the episode is over: a second lift test is refused, and nothing changes
    ok, reason = client.request(contract.SRV_LIFT_TEST, test="lift")
    assert not ok and "already ran" in reason
    # a finished lockstep episode awaits no command: no "waiting ... re-publishing" (every
    # lockstep_wait_s, 0.1 s) in the two ~/stats reports (every 2 s) that follow
    seen = client.stats_received.get("sim_node", 0)
    deadline = time.monotonic() + 10
    while client.stats_received.get("sim_node", 0) < seen + 1:
        alive()
        assert time.monotonic() < deadline, "no ~/stats from sim_node"
        time.sleep(0.05)
    first = client.stats["sim_node"]
    while client.stats_received.get("sim_node", 0) < seen + 2:
        alive()
        assert time.monotonic() < deadline, "no ~/stats from sim_node"
        time.sleep(0.05)
    last = client.stats["sim_node"]
    assert last["state"] == "finished", last
    assert last["lockstep_republish"] == first["lockstep_republish"], (first, last)


@pytest.mark.slow
def test_push_mid_grasp_is_followed_by_a_secured_regrasp(stack) -> None:
    client, children, alive, *_ = stack
    lines: list[str] = []
    out = run_demo(client, REACTIVE, lines.append, alive)
    lift, push = out["lift"], out["push"]
    assert push["t"] > 0.0 and push["distance"] < REACTIVE.push_distance, out
    assert push["t"] == pytest.approx(round(push["t"] / 0.04) * 0.04), push  # a period's end
    assert lift["disturbances"] == 1 and lift["disturbed_at"] == pytest.approx(push["t"])
    assert lift["secured_at"] is not None and lift["secured_at"] > push["t"], (lift, lines)
    assert lift["success"], (lift, lines)
    assert lift["recovery_time"] == pytest.approx(lift["secured_at"] - push["t"])


@pytest.mark.slow
def test_lockstep_step_service_and_stats(stack) -> None:
    client, children, alive, _, trace = stack
    # the stack runs on its own (lockstep on commands); /grasp/step adds a period on demand
    resp = client.call(contract.SRV_STEP)
    assert resp.success, resp.message

    # ~/stats is periodic (2 s): wait for a report of each node that counts some work, so a
    # report sent before the first period's work cannot fail the check on a slow machine
    def counted(s: dict) -> bool:
        return (
            s.get("sim_node", {}).get("periods_timed", 0) > 0  # a start-up report has none
            and s.get("perception_node", {}).get("observations", 0) > 0
            and s.get("policy_node", {}).get("commands", 0) > 0
        )

    deadline = time.monotonic() + 10
    while not counted(client.stats):
        alive()
        assert time.monotonic() < deadline, f"no ~/stats counting work: {client.stats}"
        time.sleep(0.1)
    sim = client.stats["sim_node"]
    assert sim["periods"] > 0 and sim["dropped"] == {}, sim
    # the simulator times its own lockstep periods (work, then the wait for the answer)
    assert 0 < sim["periods_timed"] <= sim["periods"], sim
    assert sim["period_wall_max_ms"] >= max(sim["work_wall_max_ms"], sim["wait_wall_max_ms"]) > 0
    assert len(sim["slow_recent"]) == min(sim["slow_periods"], 50), sim  # the last 50 kept
    for p in sim["slow_recent"]:
        assert p["work_ms"] + p["wait_ms"] > 200.0, p  # command_timeout_s 0.2 in stack.yaml
    # every node froze its start-up heap (nodekit.freeze_heap), and reports the collector's pauses
    for node, st in client.stats.items():
        if node in ("sim_node", "perception_node", "policy_node"):
            assert st["gc_frozen"] > 10_000 and st["gc_max_ms"] >= 0.0, (node, st)
    # each report names its process (a restarted node is a new pid)
    pids = {st["pid"] for n, st in client.stats.items() if n.endswith("_node")}
    assert pids == {c.proc.pid for c in children}, (pids, [c.proc.pid for c in children])
    assert client.stats["perception_node"]["observations"] > 0
    assert client.stats["policy_node"]["commands"] > 0
    # each node traces its frames (trace_dir); joined, every hop of the pipeline is timed
    deadline = time.monotonic() + 10 * frame_trace.FLUSH_S
    while (
        len(list(trace.glob("*.csv"))) < 3
        or min(h["n"] for h in frame_trace.hops(trace, 0.2)["hops"].values()) == 0
    ):
        alive()
        assert time.monotonic() < deadline, frame_trace.hops(trace, 0.2)
        time.sleep(0.2)
    hops = frame_trace.hops(trace, 0.2)
    assert hops["files"] == 3 and hops["frames"] > 0, hops
    assert {f.stem.rsplit("-", 1)[1] for f in trace.glob("*.csv")} == {
        str(c.proc.pid) for c in children
    }
    for name, h in hops["hops"].items():
        assert h["n"] > 0 and h["p50_ms"] <= h["p99_ms"] <= h["max_ms"], (name, h)
        # each hop follows its cause, but the joint state, published before the clouds are cast
        assert h["p50_ms"] >= 0.0 or name == "joint_state", (name, h)


@pytest.mark.slow
def test_inject_disturbance_example(stack) -> None:
    """The console-script example calls /grasp/disturb; a refused request exits 1."""
    client, children, alive, policy, _ = stack
    exe = str(Path(sys.executable).parent / "inject_disturbance")
    env = contract.ros_env(DOMAINS[policy])
    out = subprocess.run(
        [exe, "push", "0", "0.3", "0", "--duration", "0.1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert '"kind":"push"' in out.stdout and '"force"' in out.stdout, out.stdout
    out = subprocess.run(
        [exe, "force", "0", "0", "500", "--duration", "0.1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 1 and "exceeds 100 N" in out.stderr, out.stdout + out.stderr
    # armed: answered at once, fired by the simulator (here at once: latest = 0 s); the
    # contact state then carries it, in the world frame
    client.reset(object="cube", seed=1)  # an episode whose lift test has not run
    out = subprocess.run(
        [exe, "push", "0.3", "0", "0", "--frame", "palm", "--within", "0.01", "--latest", "0"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0 and '"armed":true' in out.stdout, out.stdout + out.stderr
    fired = client.wait_for(
        lambda c: (c.get("disturbance") or {}).get("frame") == "palm" and not c["armed"],
        20.0,
        alive,
    )
    assert fired is not None, client.contact
    # fired by its deadline (latest 0 s) wherever the hand was: the palm-frame push arrives in
    # the world frame with its speed (how far the episode had run by then depends on the load)
    assert np.linalg.norm(fired["disturbance"]["vector"]) == pytest.approx(0.3), fired


@pytest.mark.slow
@pytest.mark.parametrize("task", ["static", "reactive"])
def test_a_trial_through_the_stack_is_the_offline_trial(stack, task) -> None:
    """grasp_learning.stack_trials: trial 0 of a task through the nodes starts where the
    offline trial starts, gets the offline trial's push at its trigger distance, runs its 8 s
    and its lift test; a lockstep simulator stops at the reset's interaction_s until the lift
    test (or a reset). (Outcomes are not compared: the same stack trial still comes out
    differently now and then between runs, see grasp_learning.stack_trials.)"""
    from grasp_learning import stack_trials, trial
    from grasp_learning.config import default_config
    from grasp_learning.evaluate import load_env_config
    from grasp_policy_node.policy import read_card
    from grasp_sim_node import objects

    client, children, alive, policy, _ = stack
    # the interaction's end: the lockstep simulator stops there (on the control-period grid)
    info = client.reset(object="cube", x=0.32, y=0.03, yaw=0.5, interaction_s=0.21)
    c = client.wait_for(lambda c: c["episode"] == info["episode"] and c["t"] >= 0.2, 60, alive)
    assert c is not None and c["t"] == pytest.approx(0.2), c
    time.sleep(0.5)
    assert client.contact["t"] == pytest.approx(0.2), client.contact
    resp = client.call(contract.SRV_STEP)
    assert not resp.success and "interaction ended" in resp.message, resp.message

    cube = objects.load_object("cube")
    cfg = load_env_config(None, read_card(MODEL)) if policy == "learned" else default_config()
    start, push = trial.trial_start(cube, task, 0, cfg)
    got = stack_trials.run_stack_trial(client, "cube", cube, task, 0, cfg, alive=alive)
    ep = client.info
    assert (ep["x"], ep["y"], ep["yaw"]) == (
        float(start.obj_xy[0]),
        float(start.obj_xy[1]),
        float(start.obj_yaw),
    )
    assert ep["seed"] == got["seed"] == trial.trial_seed("cube", task, 0)
    fired = client.contact.get("disturbance")
    if task == "reactive":
        assert got["disturbances"] == 1 and fired is not None, got
        np.testing.assert_allclose(fired["vector"], push, atol=1e-12)
        assert fired["distance"] < stack_trials.services.REACTIVE_DISTANCE
    else:
        assert push is None and got["disturbances"] == 0 and fired is None
    assert set(stack_trials.RESULT_FIELDS) <= set(got) and isinstance(got["success"], bool)
    assert got["interaction_s"] == pytest.approx(EPISODE_S)
    assert (got["failure_at"] is not None) == (task == "reactive")


def test_launch_file_matches_the_launcher() -> None:
    """launch/grasp_stack.launch.py (full ROS installs) starts what grasp_launch starts, with
    the parameter file grasp_launch uses (both installed with grasp_bringup)."""
    import ast

    bringup = REPO / "src" / "grasp_bringup"
    src = (bringup / "launch" / "grasp_stack.launch.py").read_text()
    tree = ast.parse(src)
    nodes = next(
        ast.literal_eval(n.value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "NODES"
    )
    assert tuple(nodes) == tuple((pkg, exe) for _, pkg, exe in NODES)
    assert 'get_package_share_directory("grasp_bringup"), "config", "stack.yaml"' in src
    assert PARAMS == bringup / "config" / "stack.yaml" and PARAMS.is_file()


@pytest.mark.slow
def test_launcher_demo_end_to_end() -> None:
    """`grasp_launch --headless --scenario demo --policy scripted`, as the README runs it (at
    the parameter file's real-time cap): the three nodes, the push, a secured re-grasp after it,
    the lift test that holds, exit code 0. (The push is the simulator's, at the same control step
    whatever the machine's load; when the launcher timed it, it landed a few ms of sim time
    earlier or later and the scripted grasp after it sometimes dropped the cube.)"""
    cmd = [
        str(Path(sys.executable).parent / "grasp_launch"),
        "--headless",
        "--scenario",
        "demo",
        "--policy",
        "scripted",
        "--domain-id",
        str(DOMAINS["launcher"]),
    ]
    t0 = time.monotonic()
    out = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        timeout=180,
        cwd=REPO,
        env=contract.ros_env(DOMAINS["launcher"]),
    )
    wall = time.monotonic() - t0
    text = out.stdout + out.stderr
    assert "[sim] " in text and "[perception] " in text and "[policy] " in text, text
    assert "timeline (sim time since the reset):" in text and "push:" in text, text
    assert "s after the push: lift test" in text, text  # a secured re-grasp after the push
    assert "lift test: SUCCESS" in text, text
    assert out.returncode == EXIT_OK, text
    assert wall < 60.0, f"the demo took {wall:.1f} s"
