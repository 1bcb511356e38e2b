"""grasp_msgs_py.convert: every converter round-trips, and every parser refuses bad input."""

from __future__ import annotations

import array
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

try:
    import grasp_msgs_py  # noqa: F401
except ImportError:  # not installed into .venv yet (scripts/setup.sh does that)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "grasp_msgs_py"))

import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2, PointField  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from grasp_msgs_py import actions, contract, hand, qos  # noqa: E402
from grasp_msgs_py import convert as cv  # noqa: E402

DOMAIN_ID = 60
RNG = np.random.default_rng(7)


def _cloud(n: int) -> tuple[np.ndarray, np.ndarray]:
    """float32-representable points (so the round trip is exact) and random colours."""
    xyz = RNG.uniform(-1.0, 1.0, (n, 3)).astype(np.float32).astype(np.float64)
    return xyz, RNG.integers(0, 256, (n, 3), dtype=np.uint8)


# --- time ------------------------------------------------------------------------------------
@pytest.mark.parametrize("t", [0.0, 1.25, 0.999999999, 12345.000000001, 86400.5])
def test_stamp_seconds_round_trip(t: float) -> None:
    stamp = cv.stamp_from_seconds(t)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert cv.seconds_from_stamp(stamp) == pytest.approx(t, abs=1e-9)
    assert cv.stamp_from_seconds(cv.seconds_from_stamp(stamp)) == stamp


def test_stamp_edge_cases() -> None:
    assert cv.stamp_from_seconds(1.9999999999) == Time(sec=2, nanosec=0)  # rounding carries
    assert cv.stamp_from_ns(cv.stamp_to_ns(Time(sec=7, nanosec=123))) == Time(sec=7, nanosec=123)
    assert cv.stamp_to_ns(Time(sec=3, nanosec=5)) == 3_000_000_005
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="stamp"):
            cv.stamp_from_seconds(bad)
    # Time.sec is int32 on the wire: a larger one would arrive wrapped (in the past), so it is
    # refused here, by seconds and by nanoseconds alike (an ns count passed as seconds, say)
    top = cv.MAX_STAMP_SEC
    assert cv.stamp_from_ns(top * 1_000_000_000) == Time(sec=top, nanosec=0)
    msg = deserialize_message(serialize_message(cv.stamp_from_seconds(top)), Time)
    assert msg.sec == top
    for call, arg in ((cv.stamp_from_seconds, 83e9 + 1e15), (cv.stamp_from_ns, (top + 1) * 10**9)):
        with pytest.raises(ValueError, match="int32"):
            call(arg)


# --- PointCloud2 -----------------------------------------------------------------------------
def test_cloud_round_trip_exact() -> None:
    xyz, rgb = _cloud(500)
    msg = cv.cloud_to_msg(xyz, rgb, "camera_1_optical", Time(sec=3, nanosec=40_000_000))
    assert [f.name for f in msg.fields] == ["x", "y", "z", "rgb"]
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 500, 16, 8000)
    assert msg.is_dense and not msg.is_bigendian
    assert msg.header.frame_id == "camera_1_optical" and msg.header.stamp.nanosec == 40_000_000
    xyz2, rgb2 = cv.msg_to_cloud(msg)
    assert xyz2.dtype == np.float64 and rgb2.dtype == np.uint8
    np.testing.assert_array_equal(xyz2, xyz)
    np.testing.assert_array_equal(rgb2, rgb)
    # and after the wire format (CDR) too
    xyz3, rgb3 = cv.msg_to_cloud(deserialize_message(serialize_message(msg), PointCloud2))
    np.testing.assert_array_equal(xyz3, xyz)
    np.testing.assert_array_equal(rgb3, rgb)


def test_rgb_is_pcl_packed_float() -> None:
    msg = cv.cloud_to_msg(np.zeros((1, 3)), np.array([[0x12, 0x34, 0x56]], np.uint8), "w", 0.0)
    packed = np.frombuffer(msg.data, "<u4")[3]
    assert packed == 0x00123456
    assert np.frombuffer(msg.data, "<f4")[3] == np.uint32(0x00123456).view(np.float32)
    colours = RNG.integers(0, 256, (20, 3), dtype=np.uint8)
    packed = cv.pack_rgb(colours)
    for as_float in (packed.view("<f4"), packed.view("<f4").astype(">f4"), packed.astype(">u4")):
        np.testing.assert_array_equal(cv.unpack_rgb(as_float), colours)


def test_cloud_without_rgb() -> None:
    xyz, _ = _cloud(10)
    msg = cv.cloud_to_msg(xyz, None, "world", 0.0)
    assert msg.point_step == 12 and [f.name for f in msg.fields] == ["x", "y", "z"]
    xyz2, rgb2 = cv.msg_to_cloud(msg)
    np.testing.assert_array_equal(xyz2, xyz)
    assert rgb2 is None


def test_zero_points() -> None:
    msg = cv.cloud_to_msg(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), "world", 0.0)
    assert msg.width == 0 and len(msg.data) == 0
    xyz, rgb = cv.msg_to_cloud(msg)
    assert xyz.shape == (0, 3) and rgb.shape == (0, 3)
    xyz, rgb = cv.msg_to_cloud(PointCloud2(fields=msg.fields))  # height 0 as well
    assert xyz.shape == (0, 3)


def test_organised_cloud() -> None:
    xyz, rgb = _cloud(4 * 5)
    msg = cv.cloud_to_msg(xyz.reshape(4, 5, 3), rgb.reshape(4, 5, 3), "camera_2_optical", 1.0)
    assert (msg.height, msg.width, msg.row_step) == (4, 5, 80)
    xyz2, rgb2 = cv.msg_to_cloud(msg)
    np.testing.assert_array_equal(xyz2, xyz)  # row-major flattening
    np.testing.assert_array_equal(rgb2, rgb)


def test_not_dense_nan_points_dropped() -> None:
    xyz, rgb = _cloud(50)
    xyz[[3, 17, 40]] = np.nan
    xyz[8, 1] = np.nan  # one coordinate is enough
    msg = cv.cloud_to_msg(xyz.reshape(5, 10, 3), rgb.reshape(5, 10, 3), "camera_1_optical", 0.0)
    assert not msg.is_dense and msg.height == 5
    keep = np.isfinite(xyz).all(axis=1)
    xyz2, rgb2 = cv.msg_to_cloud(msg)
    assert len(xyz2) == 46
    np.testing.assert_array_equal(xyz2, xyz[keep])
    np.testing.assert_array_equal(rgb2, rgb[keep])
    xyz3, _ = cv.msg_to_cloud(msg, skip_nans=False)
    assert len(xyz3) == 50 and np.isnan(xyz3[3]).all()


def _hand_built(
    order: str, xyz: np.ndarray, rgb: np.ndarray, height: int, rgb_type: int, row_pad: int
) -> PointCloud2:
    """A cloud as another driver might write it: shuffled fields, float64 x, an extra field,
    padding inside points and at row ends, either byte order."""
    code = "u4" if rgb_type == PointField.UINT32 else "f4"
    dt = np.dtype(
        {
            "names": ["rgb", "z", "intensity", "x", "y"],
            "formats": [order + code, order + "f4", order + "u2", order + "f8", order + "f4"],
            "offsets": [0, 4, 8, 12, 24],
            "itemsize": 32,
        }
    )
    n = len(xyz)
    pts = np.zeros(n, dt)
    pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pts["intensity"] = 7
    packed = cv.pack_rgb(rgb)
    pts["rgb"] = packed if code == "u4" else packed.view(np.float32)
    width = n // height
    rows = np.frombuffer(pts.tobytes(), np.uint8).reshape(height, width * 32)
    data = np.concatenate([rows, np.full((height, row_pad), 0xAB, np.uint8)], axis=1)
    fields = [
        PointField(name="y", offset=24, datatype=PointField.FLOAT32, count=1),
        PointField(name="rgb", offset=0, datatype=rgb_type, count=1),
        PointField(name="x", offset=12, datatype=PointField.FLOAT64, count=1),
        PointField(name="intensity", offset=8, datatype=PointField.UINT16, count=1),
        PointField(name="z", offset=4, datatype=PointField.FLOAT32, count=1),
    ]
    msg = PointCloud2(
        height=height,
        width=width,
        fields=fields,
        is_bigendian=order == ">",
        point_step=32,
        row_step=width * 32 + row_pad,
        is_dense=True,
    )
    msg.data = array.array("B", data.tobytes())
    return msg


@pytest.mark.parametrize("order", [">", "<"], ids=["big_endian", "little_endian"])
@pytest.mark.parametrize("rgb_type", [PointField.FLOAT32, PointField.UINT32])
@pytest.mark.parametrize("height,row_pad", [(1, 0), (3, 0), (3, 8)])
def test_foreign_cloud_layouts(order: str, rgb_type: int, height: int, row_pad: int) -> None:
    xyz, rgb = _cloud(12)
    msg = _hand_built(order, xyz, rgb, height, rgb_type, row_pad)
    xyz2, rgb2 = cv.msg_to_cloud(msg)
    np.testing.assert_array_equal(xyz2, xyz)
    np.testing.assert_array_equal(rgb2, rgb)
    msg.is_bigendian = not msg.is_bigendian  # the flag matters: wrong order, other numbers
    assert not np.array_equal(cv.msg_to_cloud(msg, skip_nans=False)[0], xyz)


def test_cloud_errors() -> None:
    xyz, rgb = _cloud(4)
    good = cv.cloud_to_msg(xyz, rgb, "world", 0.0)

    def variant(**changes) -> PointCloud2:
        msg = deserialize_message(serialize_message(good), PointCloud2)
        for key, value in changes.items():
            setattr(msg, key, value)
        return msg

    no_z = [f for f in good.fields if f.name != "z"]
    with pytest.raises(ValueError, match=r"lacks field\(s\) \['z'\]"):
        cv.msg_to_cloud(variant(fields=no_z))
    with pytest.raises(ValueError, match="data has 60 bytes, expected"):
        cv.msg_to_cloud(variant(data=array.array("B", bytes(60))))
    with pytest.raises(ValueError, match=r"data has 64 bytes, expected row_step \* height = 80"):
        cv.msg_to_cloud(variant(width=5, row_step=80))
    odd = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=1) for f in no_z]
    odd.append(PointField(name="z", offset=8, datatype=42, count=1))
    with pytest.raises(ValueError, match="'z' has unsupported datatype 42"):
        cv.msg_to_cloud(variant(fields=odd))
    odd[-1] = PointField(name="z", offset=8, datatype=PointField.FLOAT32, count=3)
    with pytest.raises(ValueError, match="'z' has count 3"):
        cv.msg_to_cloud(variant(fields=odd))
    odd[-1] = PointField(name="z", offset=14, datatype=PointField.FLOAT32, count=1)
    with pytest.raises(ValueError, match="exceeds point_step 16"):
        cv.msg_to_cloud(variant(fields=odd))
    bad_rgb = [f for f in good.fields if f.name != "rgb"]
    bad_rgb.append(PointField(name="rgb", offset=12, datatype=PointField.INT16, count=1))
    with pytest.raises(ValueError, match="'rgb' must be FLOAT32 or UINT32"):
        cv.msg_to_cloud(variant(fields=bad_rgb))
    with pytest.raises(ValueError, match="row_step"):
        cv.msg_to_cloud(variant(row_step=8, height=1))
    with pytest.raises(ValueError, match="xyz must be"):
        cv.cloud_to_msg(np.zeros((4, 2)), None, "world", 0.0)
    with pytest.raises(ValueError, match="rgb shape"):
        cv.cloud_to_msg(xyz, rgb[:3], "world", 0.0)
    with pytest.raises(ValueError, match="uint8"):
        cv.cloud_to_msg(xyz, rgb.astype(np.int64), "world", 0.0)


# --- JointState ------------------------------------------------------------------------------
def test_joint_state_round_trip_and_reorder() -> None:
    names = hand.ALL_JOINTS
    pos, vel, eff = RNG.normal(size=(3, len(names)))
    msg = cv.joint_state_to_msg(names, pos, vel, eff, stamp=2.5)
    assert list(msg.name) == list(names) and msg.header.stamp == Time(sec=2, nanosec=500_000_000)
    out = cv.msg_to_joints(deserialize_message(serialize_message(msg), JointState), names)
    for key, value in (("position", pos), ("velocity", vel), ("effort", eff)):
        np.testing.assert_array_equal(out[key], value)
    perm = RNG.permutation(len(names))
    shuffled = cv.joint_state_to_msg([names[i] for i in perm], pos[perm], None, None, stamp=0.0)
    out = cv.msg_to_joints(shuffled, names)
    np.testing.assert_array_equal(out["position"], pos)
    assert out["velocity"] is None and out["effort"] is None


def test_joint_state_errors() -> None:
    names = list(hand.FINGER_JOINTS)
    msg = cv.joint_state_to_msg(names[:-1] + ["f9_prox"], np.zeros(8), stamp=0.0)
    with pytest.raises(ValueError, match=r"unknown \['f9_prox'\], missing \['f3_dist'\]"):
        cv.msg_to_joints(msg, names)
    with pytest.raises(ValueError, match=r"unknown \[\], missing \['f3_dist'\]"):
        cv.msg_to_joints(cv.joint_state_to_msg(names[:-1], np.zeros(7), stamp=0.0), names)
    short = JointState(name=names, position=[0.0] * 8, velocity=[0.0] * 7)
    with pytest.raises(ValueError, match="velocity has 7 values for 8 names"):
        cv.msg_to_joints(short, names)
    with pytest.raises(ValueError, match="duplicate"):
        cv.msg_to_joints(JointState(name=names + names[:1], position=[0.0] * 9), names)
    with pytest.raises(ValueError, match=r"position has shape \(7,\), expected \(8,\)"):
        cv.joint_state_to_msg(names, np.zeros(7))


# --- command ---------------------------------------------------------------------------------
def test_command_round_trip() -> None:
    action = np.array([-1.0, 1.0, -0.5, 0.0, 0.125, 0.9, -0.3])
    stamp = Time(sec=11, nanosec=40_000_000)
    msg = cv.command_to_msg(action, stamp)
    assert tuple(msg.name) == contract.COMMAND_NAMES == actions.ACTION_NAMES
    wire = deserialize_message(serialize_message(msg), JointState)
    action2, stamp2 = cv.msg_to_command(wire)
    np.testing.assert_array_equal(action2, action)
    assert cv.stamp_to_ns(stamp2) == cv.stamp_to_ns(stamp)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1.0000001, -3.0, 1e300])
def test_command_rejects_bad_values(value: float) -> None:
    action = np.zeros(7)
    action[4] = value
    with pytest.raises(ValueError, match="'f1'"):
        cv.command_to_msg(action, 0.0)
    raw = cv.joint_state_to_msg(contract.COMMAND_NAMES, action, stamp=0.0)  # a foreign sender
    with pytest.raises(ValueError, match="not finite or outside"):
        cv.msg_to_command(raw)


def test_command_rejects_bad_shape_and_names() -> None:
    with pytest.raises(ValueError, match="shape"):
        cv.command_to_msg(np.zeros(8), 0.0)
    with pytest.raises(ValueError, match="missing"):
        cv.msg_to_command(cv.joint_state_to_msg(hand.FINGER_MOTORS, np.zeros(4), stamp=0.0))
    with pytest.raises(ValueError, match="no position"):
        cv.msg_to_command(JointState(name=list(contract.COMMAND_NAMES)))


# --- observation -----------------------------------------------------------------------------
def test_observation_round_trip() -> None:
    vec = RNG.normal(size=174).astype(np.float32)
    stamp = Time(sec=4, nanosec=80_000_000)
    msg = cv.obs_to_msg(vec, stamp, "grasp-obs-v1")
    wire = deserialize_message(serialize_message(msg), JointState)
    vec2, stamp2, version = cv.msg_to_obs(wire, 174, expected_version="grasp-obs-v1")
    assert vec2.dtype == np.float32
    np.testing.assert_array_equal(vec2, vec)
    assert stamp2 == stamp and version == "grasp-obs-v1"
    named = cv.obs_to_msg(vec[:3], stamp, "v", names=["a", "b", "c"])
    assert list(named.name) == ["a", "b", "c"]


def test_observation_errors() -> None:
    msg = cv.obs_to_msg(np.zeros(10), 0.0, "grasp-obs-v1")
    with pytest.raises(ValueError, match="10 values, expected 11"):
        cv.msg_to_obs(msg, 11)
    with pytest.raises(ValueError, match="version 'grasp-obs-v1', expected 'grasp-obs-v2'"):
        cv.msg_to_obs(msg, 10, expected_version="grasp-obs-v2")
    msg.header.frame_id = ""
    with pytest.raises(ValueError, match="no layout version"):
        cv.msg_to_obs(msg, 10)
    nan = cv.obs_to_msg(np.array([0.0, np.nan, 1.0]), 0.0, "v")
    with pytest.raises(ValueError, match=r"non-finite values at indices \[1\]"):
        cv.msg_to_obs(nan, 3)
    with pytest.raises(ValueError, match="1-D"):
        cv.obs_to_msg(np.zeros((2, 2)), 0.0, "v")
    with pytest.raises(ValueError, match="layout_version"):
        cv.obs_to_msg(np.zeros(2), 0.0, "")


def test_layout_round_trip() -> None:
    layout = {"version": "grasp-obs-v1", "size": 3, "fields": [{"name": "d", "start": 0}]}
    msg = cv.layout_to_msg(layout, names=["d[0]", "d[1]", "d[2]"])
    back = cv.msg_to_layout(msg)
    assert back == {**layout, "names": ["d[0]", "d[1]", "d[2]"]}
    with pytest.raises(ValueError, match="2 names for size 3"):
        cv.layout_to_msg(layout, names=["a", "b"])
    with pytest.raises(ValueError, match="not JSON"):
        cv.msg_to_layout(type(msg)(data="{"))
    with pytest.raises(ValueError, match="'size'"):
        cv.layout_to_msg({"version": "v"})


# --- poses, markers, camera info -------------------------------------------------------------
def test_pose_round_trip() -> None:
    pos = np.array([0.1, -0.2, 0.06])
    quat = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])
    msg = cv.pose_to_msg(pos, quat, contract.WORLD_FRAME, 1.0)
    assert msg.header.frame_id == "world" and msg.pose.orientation.w == quat[0]
    pos2, quat2 = cv.msg_to_pose(msg)
    np.testing.assert_array_equal(pos2, pos)
    np.testing.assert_array_equal(quat2, quat)
    with pytest.raises(ValueError, match="not unit"):
        cv.pose_to_msg(pos, np.array([1.0, 1.0, 0.0, 0.0]), "world", 0.0)
    with pytest.raises(ValueError, match="not finite"):
        cv.pose_to_msg(np.array([0.0, np.nan, 0.0]), quat, "world", 0.0)


def test_keypoint_markers() -> None:
    kp = RNG.normal(size=(hand.N_KEYPOINTS, 3))
    nearest = kp + 0.01
    nearest[2] = np.nan  # no nearest point for key point 2: no segment
    arr = cv.keypoint_markers(kp, nearest, "world", Time(sec=1))
    spheres, lines = arr.markers
    assert (spheres.type, spheres.id, lines.type, lines.id) == (
        Marker.SPHERE_LIST,
        0,
        Marker.LINE_LIST,
        1,
    )
    assert spheres.header.frame_id == lines.header.frame_id == "world"
    got = np.array([[p.x, p.y, p.z] for p in spheres.points])
    np.testing.assert_array_equal(got, kp)
    seg = np.array([[p.x, p.y, p.z] for p in lines.points]).reshape(-1, 2, 3)
    keep = np.arange(16) != 2
    np.testing.assert_array_equal(seg[:, 0], kp[keep])
    np.testing.assert_array_equal(seg[:, 1], nearest[keep])
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        cv.keypoint_markers(kp, nearest[:3], "world", 0.0)


def test_camera_info_round_trip() -> None:
    intr = cv.intrinsics_from_fovy(640, 480, 45.0)
    assert intr.fy == pytest.approx(240.0 / math.tan(math.radians(22.5)))
    msg = cv.camera_info_to_msg(*intr, frame_id="camera_1_optical", stamp=0.04)
    assert msg.k[8] == 1.0 and msg.p[10] == 1.0 and list(msg.d) == [0.0] * 5
    assert cv.msg_to_intrinsics(msg) == intr
    assert cv.msg_to_intrinsics(cv.camera_info_to_msg(64, 48, 50, 50, 32, 24, "c")).fx == 50.0
    with pytest.raises(ValueError, match="bad intrinsics"):
        cv.camera_info_to_msg(0, 480, 1.0, 1.0, 0.0, 0.0, "c")


# --- contract and QoS ------------------------------------------------------------------------
def test_ros_env() -> None:
    base = {"_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1", "ROS_LOCALHOST_ONLY": "0", "PATH": "/bin"}
    env = contract.ros_env(63, base)
    assert env == {
        "PATH": "/bin",
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": "63",
    }
    for bad in (-1, 102, "5", True):
        with pytest.raises(ValueError, match="domain id"):
            contract.ros_env(bad)


def test_apply_ros_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_STATIC_PEERS"):
        monkeypatch.setenv(key, "x")  # so that monkeypatch restores them afterwards
    contract.apply_ros_env(64)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_DOMAIN_ID"] == "64" and "ROS_STATIC_PEERS" not in os.environ


def test_contract_imports_without_rclpy() -> None:
    pkg_root = str(Path(contract.__file__).resolve().parents[1])
    env = contract.ros_env(DOMAIN_ID)
    env["PYTHONPATH"] = os.pathsep.join([pkg_root, env.get("PYTHONPATH", "")])
    code = "import sys, grasp_msgs_py.contract, grasp_msgs_py.hand; print('rclpy' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_qos_choices() -> None:
    assert set(qos.TOPIC_QOS) == set(contract.TOPIC_TYPES)
    assert qos.SENSOR_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.COMMAND_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert qos.LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    sub = qos.compatible_qos([qos.SENSOR_QOS, qos.COMMAND_QOS])
    assert sub.reliability == ReliabilityPolicy.BEST_EFFORT
    assert sub.durability == DurabilityPolicy.VOLATILE
    sub = qos.compatible_qos([qos.LATCHED_QOS])
    assert sub.reliability == ReliabilityPolicy.RELIABLE
    assert sub.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.compatible_qos([]).reliability == ReliabilityPolicy.BEST_EFFORT


# --- over DDS --------------------------------------------------------------------------------
@pytest.fixture
def ros_context(monkeypatch: pytest.MonkeyPatch):
    for key, value in contract.ros_env(DOMAIN_ID, base={}).items():
        monkeypatch.setenv(key, value)
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    yield context
    rclpy.try_shutdown(context=context)


def test_cloud_over_dds(ros_context: Context) -> None:
    topic = contract.CAMERA_POINTS[0]
    talker = rclpy.create_node("cloud_talker", context=ros_context)
    listener = rclpy.create_node("cloud_listener", context=ros_context)
    received: list[PointCloud2] = []
    listener.create_subscription(PointCloud2, topic, received.append, qos.SENSOR_QOS)
    pub = talker.create_publisher(PointCloud2, topic, qos.SENSOR_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(talker)
    executor.add_node(listener)
    xyz, rgb = _cloud(3000)
    stamp = Time(sec=5, nanosec=120_000_000)
    msg = cv.cloud_to_msg(xyz, rgb, contract.CAMERA_FRAMES[0], stamp)
    try:
        deadline = time.monotonic() + 5.0
        while not received and time.monotonic() < deadline:
            pub.publish(msg)  # best effort: repeat until discovery has matched the two
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
    assert received, "no cloud within 5 s"
    got = received[0]
    assert got.header.stamp == stamp and got.header.frame_id == "camera_1_optical"
    xyz2, rgb2 = cv.msg_to_cloud(got)
    np.testing.assert_array_equal(xyz2, xyz)
    np.testing.assert_array_equal(rgb2, rgb)


def test_action_finger_ranges() -> None:
    """a = 1 closes fingers 1 and 2 to the joint limit and finger 3 to its own range's end; a <= 0
    is the open hand; to_normalised inverts to_physical inside the ranges."""
    scale = actions.ActionScale()
    a = np.array([[0.5, -0.5, 1.0, 1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, -1.0, -0.3, 0.0, -1.0]])
    v, f = actions.to_physical(a)
    np.testing.assert_allclose(v[0], [0.5 * scale.v, -0.5 * scale.v, scale.w])
    np.testing.assert_allclose(
        f[0], [scale.spread_max, hand.PROX_RANGE[1], hand.PROX_RANGE[1], scale.f3_max]
    )
    assert scale.f3_max < hand.PROX_RANGE[1]
    np.testing.assert_array_equal(f[1], 0.0)
    np.testing.assert_allclose(actions.to_normalised(v[0], f[0]), a[0])
    wide = actions.ActionScale(f3_max=hand.PROX_RANGE[1])  # the range runs before it had
    assert actions.to_physical(a, wide)[1][0, 3] == hand.PROX_RANGE[1]
