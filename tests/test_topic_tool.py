"""grasp_msgs_py.topic_tool (grasp_topic), run as a subprocess against this process's publishers."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

try:
    import grasp_msgs_py  # noqa: F401
except ImportError:  # not installed into .venv yet (scripts/setup.sh does that)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "grasp_msgs_py"))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from grasp_msgs_py import contract, qos, topic_tool  # noqa: E402
from grasp_msgs_py import convert as cv  # noqa: E402

DOMAIN_ID = 61
RATE_HZ = 10.0
CHATTER = "/tool_test/chatter"
POINTS = "/tool_test/points"  # best effort (sensor-data QoS)
LAYOUT = "/tool_test/layout"  # latched, published once


@pytest.fixture(scope="module")
def publishers():
    """A node publishing CHATTER and POINTS at RATE_HZ and LAYOUT once, spun in a thread."""
    with pytest.MonkeyPatch.context() as mp:
        for key, value in contract.ros_env(DOMAIN_ID, base={}).items():
            mp.setenv(key, value)
        mp.delenv("ROS_STATIC_PEERS", raising=False)
        context = Context()
        rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = rclpy.create_node("tool_test_publisher", context=context)
    chatter = node.create_publisher(String, CHATTER, qos.STATE_QOS)
    points = node.create_publisher(PointCloud2, POINTS, qos.SENSOR_QOS)
    layout = node.create_publisher(String, LAYOUT, qos.LATCHED_QOS)
    layout.publish(String(data='{"version": "grasp-obs-v1", "size": 174}'))
    xyz = np.arange(300, dtype=np.float64).reshape(100, 3) / 100.0
    rgb = np.full((100, 3), (255, 128, 0), dtype=np.uint8)
    count = [0]

    def tick() -> None:
        count[0] += 1
        chatter.publish(String(data=f"hello grasp {count[0]}"))
        points.publish(cv.cloud_to_msg(xyz, rgb, "camera_1_optical", count[0] / RATE_HZ))

    node.create_timer(1.0 / RATE_HZ, tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield
    executor.shutdown()
    thread.join(timeout=5)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def run_tool(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    env = contract.ros_env(DOMAIN_ID)  # the child re-bootstraps its library path
    pkg_root = str(Path(topic_tool.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([pkg_root, env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "grasp_msgs_py.topic_tool", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_list_shows_topics_and_types(publishers) -> None:
    out = run_tool("list", "-t", "--wait", "6")  # it returns once settled; 6 s for a loaded machine
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert f"{CHATTER} [std_msgs/msg/String]" in lines, out.stdout
    assert f"{POINTS} [sensor_msgs/msg/PointCloud2]" in lines, out.stdout


def test_list_waits_for_another_nodes_topics_not_just_the_node() -> None:
    own = {"/parameter_events"}
    settle = topic_tool.LIST_SETTLE_S
    assert not topic_tool.list_settled({"/parameter_events"}, own, 10 * settle)  # only ours
    assert not topic_tool.list_settled({"/parameter_events", CHATTER}, own, 0.5 * settle)
    assert topic_tool.list_settled({"/parameter_events", CHATTER}, own, settle)


def test_echo_once(publishers) -> None:
    out = run_tool("echo", CHATTER, "--once", "--timeout", "10")
    assert out.returncode == 0, out.stderr
    assert re.fullmatch(r"data: 'hello grasp \d+'\n---\n", out.stdout), out.stdout


def test_echo_field_and_relative_name(publishers) -> None:
    out = run_tool("echo", CHATTER[1:], "--count", "2", "--field", "data", "--timeout", "10")
    assert out.returncode == 0, out.stderr
    assert len(re.findall(r"^'hello grasp \d+'$", out.stdout, re.M)) == 2, out.stdout


def test_echo_best_effort_cloud(publishers) -> None:
    out = run_tool("echo", POINTS, "--once", "--timeout", "10")
    assert out.returncode == 0, out.stderr
    assert "width: 100" in out.stdout and "frame_id: 'camera_1_optical'" in out.stdout
    assert "points:  # first 5 of 100" in out.stdout
    assert "- {x: 0.03, y: 0.04, z: 0.05, rgb: [255, 128, 0]}" in out.stdout
    assert "data: <1600 bytes>" in out.stdout


def test_echo_latched(publishers) -> None:
    out = run_tool("echo", LAYOUT, "--once", "--timeout", "10")
    assert out.returncode == 0, out.stderr
    assert "grasp-obs-v1" in out.stdout


def test_hz(publishers) -> None:
    out = run_tool("hz", POINTS, "--duration", "2.5")
    assert out.returncode == 0, out.stderr + out.stdout
    rate = float(re.search(r"average rate: ([0-9.]+)", out.stdout).group(1))
    assert 5.0 < rate < 15.0, out.stdout
    assert re.search(r"min: [0-9.]+s max: [0-9.]+s std dev: [0-9.]+s window: \d+", out.stdout)


def test_bad_and_unknown_topics(publishers) -> None:
    out = run_tool("echo", "/bad name!", "--once")
    assert out.returncode == 2 and "invalid topic name" in out.stderr
    out = run_tool("hz", "/tool_test/nothing_here", "--wait", "0.5", "--duration", "1")
    assert out.returncode == 2 and "unknown topic /tool_test/nothing_here" in out.stderr
    out = run_tool("echo", CHATTER, "--once", "--field", "nope", "--timeout", "10")
    assert out.returncode == 2 and "no field 'nope'" in out.stderr


# --- in-process helpers (no DDS) -------------------------------------------------------------
def test_format_abbreviates_long_arrays() -> None:
    names = [f"j{i}" for i in range(20)]
    msg = cv.joint_state_to_msg(names, np.arange(20.0), stamp=1.5)
    text = topic_tool.format_message(msg)
    assert "position: <20 values, min 0.0, max 19.0>" in text
    assert "name: <20 elements: 'j0', 'j1', 'j2', ...>" in text
    assert "nanosec: 500000000" in text and "velocity: []" in text
    short = cv.joint_state_to_msg(names[:3], np.array([1.0, 2.5, -3.0]), stamp=0.0)
    assert "position: [1.0, 2.5, -3.0]" in topic_tool.format_message(short)
    assert topic_tool.format_message(msg, "position.3") == "3.0"
    full = topic_tool.format_message(msg, "position", limit=100)
    assert full.startswith("[0.0, 1.0") and full.endswith("19.0]")


def test_import_message_type() -> None:
    assert topic_tool.import_message_type("sensor_msgs/msg/JointState") is JointState
    assert topic_tool.import_message_type("std_msgs/String") is String
    for bad in ("nope_msgs/msg/Thing", "std_msgs/msg/Nope", "std_msgs"):
        with pytest.raises(topic_tool.UsageError):
            topic_tool.import_message_type(bad)
