"""The node stack and the offline environment see the same thing: sim_node + perception_node as
separate processes (lockstep on commands) against grasp_learning.env.GraspEnv, from the same
reset, with the same actions; the observations must agree to float32 precision.

The test plays the policy: an open-loop action sequence (reach forward, then close the hand, so
that contacts and finger torques are covered whatever a policy would do) steps the environment,
and the same actions go through the ActionFilter (the policy node's job; the environment filters
internally) to the simulator node as the commands answering the latest clouds. A push armed
through /grasp/disturb (`within` the reactive task's 2 cm) must fire at the control step where
the trial runner's rule (grasp_sim_node.reactive) pushes the offline environment's object.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_domain import set_ros_domain

from grasp_bringup.processes import PARAMS_IN_TREE, start_node, stop_children
from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import contract, obs_layout, qos
from grasp_msgs_py import convert as cv

DOMAIN_ID = 77  # and 78 (full-frame clouds)
pytestmark = pytest.mark.slow  # node processes (the fast tier: -m "not slow")

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / PARAMS_IN_TREE
START = {"x": 0.3, "y": 0.05, "yaw": 0.2}
PUSH = [-0.3, 0.1, 0.0]  # m/s in the palm frame: into the hand and sideways, so it still closes
STEPS = 55  # 2.2 s: approach, first contacts, closing
REACH_STEPS = 33


def action(k: int) -> np.ndarray:
    """Reach towards the object for REACH_STEPS, then stop and close all fingers."""
    if k < REACH_STEPS:
        return np.array([[0.6, 0.15, 0.0, 0.0, 0.0, 0.0, 0.0]])
    return np.array([[0.0, 0.0, 0.0, 0.0, 0.9, 0.9, 1.0]])


S = obs_layout.SLICES


@pytest.fixture(scope="module", params=[False, True], ids=["roi", "full_frame"])
def nodes(request):
    """sim_node casting the object's image region (default) or every pixel (organised clouds
    with NaN for no hit): the object's points, hence the observations, are the same."""
    domain = DOMAIN_ID + int(request.param)
    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, domain)
        sim_args = ["real_time_factor:=0.0", f"full_frame_clouds:={str(request.param).lower()}"]
        children = [
            start_node("sim_node", domain, PARAMS, sim_args, keep=None),
            start_node("perception_node", domain, PARAMS, keep=None),
        ]
        client = StackClient(domain_id=domain, name="parity_test")
        try:
            names = ("sim_node", "perception_node")

            def alive() -> None:
                for c in children:
                    assert c.returncode is None, "\n".join(c.tail)

            deadline = time.monotonic() + 60
            while not set(names) <= set(client.node.get_node_names()):
                alive()
                assert time.monotonic() < deadline, "nodes did not come up"
                time.sleep(0.1)
            yield client, children
        finally:
            client.close()
            stop_children(children, 5.0, print)
    for c in children:
        assert c.returncode == 0, f"{c.label} exited with {c.returncode}:\n" + "\n".join(c.tail)


def test_stack_observation_equals_offline_env(nodes) -> None:
    from sensor_msgs.msg import JointState

    from grasp_learning.config import default_config
    from grasp_learning.env import GraspEnv
    from grasp_msgs_py import hand
    from grasp_msgs_py.services import REACTIVE_DISTANCE
    from grasp_policy_node.action_filter import ActionFilter
    from grasp_sim_node import objects
    from grasp_sim_node.placement import Placement
    from grasp_sim_node.reactive import hand_object_distance

    client, children = nodes
    got: dict[int, np.ndarray] = {}
    cond = threading.Condition()

    def on_obs(msg: JointState) -> None:
        vec, stamp, _ = cv.msg_to_obs(msg, obs_layout.SIZE, obs_layout.VERSION)
        with cond:
            got[cv.stamp_to_ns(stamp)] = vec
            cond.notify_all()

    client.node.create_subscription(JointState, contract.OBSERVATION, on_obs, qos.OBSERVATION_QOS)
    cmd_pub = client.node.create_publisher(JointState, contract.COMMAND, qos.COMMAND_QOS)
    deadline = time.monotonic() + 20
    while (
        client.node.count_subscribers(contract.COMMAND) < 1
        or client.node.count_publishers(contract.OBSERVATION) < 1
    ):
        assert time.monotonic() < deadline, "no command subscriber / observation publisher"
        time.sleep(0.05)

    cfg = default_config()
    cfg.noise_sigma = 0.0
    env = GraspEnv(cfg, objects=[objects.load_object("cube")])
    obs_env, _ = env.reset(
        options={
            "obj": 0,
            "kind": "normal",
            "motion": "static",
            "placement": Placement(xy=np.array([START["x"], START["y"]]), yaw=START["yaw"]),
        }
    )
    info = client.reset(object="cube", motion="static", **START)
    armed = client.disturb(kind="push", vector=PUSH, frame="palm", within=REACTIVE_DISTANCE)
    assert armed["armed"] and armed["t"] == 0.0, armed  # lockstep: nothing has run yet
    stamp_ns = info["reset_ns"]
    pushed_at = None  # the offline env's push: control step, world vector
    filt = ActionFilter(1, cfg.action_cutoff_hz)
    worst = np.zeros(obs_layout.SIZE)

    for k in range(STEPS + 1):
        with cond:
            ok = cond.wait_for(lambda ns=stamp_ns: ns in got, timeout=20.0)
        assert ok, (
            f"no observation for the cloud at {stamp_ns / 1e9:.3f} s (step {k}):\n"
            + "\n".join(list(children[1].tail)[-10:])
        )
        diff = np.abs(got[stamp_ns].astype(np.float64) - obs_env.astype(np.float64))
        # V is a unit vector towards the nearest point: the clouds' float32 rounding (~3e-8 m)
        # moves it by up to ~2 * 3e-8 / d, so very near key points get that much slack
        d = np.maximum(obs_env[S["d"]].astype(np.float64), 1e-6)
        diff[S["V"]] = np.maximum(diff[S["V"]] - np.repeat(1e-7 / d, 3), 0.0)
        worst = np.maximum(worst, diff)
        if k == STEPS:
            break
        a = action(k)
        obs_env, *_ = env.step(a[0])
        sim = env.vec.sim
        if pushed_at is None and hand_object_distance(sim)[0] < REACTIVE_DISTANCE:
            dv = hand.yaw_matrix(sim.wrist_q()[0, 3]) @ np.asarray(PUSH)
            sim.push([0], dv[None])
            pushed_at = (k + 1, dv)
        cmd_pub.publish(cv.command_to_msg(np.clip(filt(a)[0], -1, 1), cv.stamp_from_ns(stamp_ns)))
        stamp_ns += 40_000_000  # one control period

    by_field = {f.name: float(worst[S[f.name]].max()) for f in obs_layout.FIELDS}
    print("largest |stack - env| per field (V: beyond the float32 slack):", by_field)
    assert got, "no observations"
    assert pushed_at is not None, "the hand never came within the push's distance"
    fired = client.wait_for(lambda c: c.get("disturbance") is not None, 10.0)
    assert fired is not None, "the armed push never fired"
    push = fired["disturbance"]
    assert push["t"] == pytest.approx(pushed_at[0] * 0.04), (push, pushed_at)
    np.testing.assert_allclose(push["vector"], pushed_at[1], atol=1e-12)
    assert push["distance"] < REACTIVE_DISTANCE and not fired["armed"], fired
    # the episode really did something: the fingers closed on the object (torques)
    assert float(np.abs(obs_env[S["q"]]).max()) > 0.3, "the fingers never closed"
    assert float(np.abs(obs_env[S["tau"]]).max()) > 0.05, "no finger torque"
    assert float(obs_env[S["d"]].min()) < 0.01, "the hand never reached the object"
    # float32 transport of the clouds (the PointCloud2 format) is the only difference
    assert max(by_field.values()) < 1e-5, by_field
    assert by_field["q"] == by_field["tau"] == by_field["theta"] == 0.0, by_field
