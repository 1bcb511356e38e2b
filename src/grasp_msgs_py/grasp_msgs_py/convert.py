"""numpy <-> standard ROS 2 messages: where the stack's messages are built and parsed.

Bulk data goes through numpy views (structured dtypes over the message buffer), never a Python
loop per point; every parser validates and raises ValueError naming what is wrong.

Design decisions (the types are all standard, so no interface package has to be built):

- Command, `sensor_msgs/JointState`: std_msgs/Float64MultiArray has no header, but the command
  must carry the stamp of the cloud it answers (lockstep and latency checks). JointState is
  stamped and named: name = contract.COMMAND_NAMES (actions.ACTION_NAMES),
  position = the policy's normalised action in [-1, 1]; velocity and effort stay empty. The
  action, not physical targets, because the wrist entries are velocities and the finger entries
  angle targets (no single JointState field fits both), because [-1, 1] is trivially checked
  on both ends, and because the scaling to physical units (hand.WRIST_VMAX, hand.JOINT_RANGES)
  then lives in one place, the simulator's PD layer, shared by training and deployment.
- Observation, `sensor_msgs/JointState` again: std_msgs/Float32MultiArray has no header either,
  and the policy must copy the cloud stamp into its command. position = the vector (float64
  holds float32 values exactly), header.stamp = the cloud stamp, header.frame_id = the layout
  version (obs_layout.VERSION; JointState gives frame_id no meaning), so a consumer refuses a
  vector of another layout per message. name is empty by default to keep the 25 Hz message
  small. The layout itself (fields, units, slices, entry names) goes once, latched, on
  /grasp/observation_layout as `std_msgs/String` holding JSON (obs_layout.describe()): it is
  read once per run, by people and tools as much as by code, and JSON keeps it extensible.
- Clouds: x, y, z float32 and rgb as the PCL packed float (uint32 0x00RRGGBB reinterpreted as
  float32), little endian, point_step 16 (12 without colour).
"""

from __future__ import annotations

import array
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped
from numpy.lib.recfunctions import structured_to_unstructured
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from grasp_msgs_py import contract

StampLike = Time | float  # also anything with .to_msg() -> Time, e.g. rclpy.time.Time

# --- time ------------------------------------------------------------------------------------
_NS = 1_000_000_000

# --- value bounds (checked after the cast to the type the consumer computes in) --------------
# Finite is not enough: a float64 of 1e39 becomes inf as float32, and a float32 of 1e30 overflows
# when squared (distances, norms). Cloud coordinates beyond 10 km and observation entries beyond
# 1e6 are nothing this hand ever sees; both bounds leave squares and sums of squares far inside
# float32.
MAX_CLOUD_COORD = 1.0e4  # m
MAX_OBS_ABS = 1.0e6


MAX_STAMP_SEC = 2**31 - 1  # builtin_interfaces/Time.sec is int32: beyond it the wire wraps


def _time(sec: int, nanosec: int, what: str) -> Time:
    if sec > MAX_STAMP_SEC:  # rclpy would serialise it modulo 2**32: a stamp in the past
        raise ValueError(f"stamp {what} is beyond Time.sec's int32 range ({MAX_STAMP_SEC} s)")
    return Time(sec=int(sec), nanosec=int(nanosec))


def stamp_from_seconds(t: float) -> Time:
    """builtin_interfaces/Time from seconds (>= 0), nanoseconds rounded to nearest."""
    t = float(t)
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"stamp seconds must be finite and >= 0, got {t}")
    sec = math.floor(t)
    nanosec = round((t - sec) * _NS)
    if nanosec >= _NS:
        sec, nanosec = sec + 1, nanosec - _NS
    return _time(sec, nanosec, f"{t:g} s")


def seconds_from_stamp(stamp: Time) -> float:
    """Seconds as a float (ns-exact only up to ~100 days; compare stamps with stamp_to_ns)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp: Time) -> int:
    """Exact integer nanoseconds: the key for matching a command to the cloud it answers."""
    return stamp.sec * _NS + stamp.nanosec


def stamp_from_ns(ns: int) -> Time:
    if ns < 0:
        raise ValueError(f"stamp nanoseconds must be >= 0, got {ns}")
    return _time(ns // _NS, ns % _NS, f"{ns} ns")


def _as_time(stamp: StampLike) -> Time:
    if isinstance(stamp, Time):
        return Time(sec=stamp.sec, nanosec=stamp.nanosec)
    if hasattr(stamp, "to_msg"):
        return stamp.to_msg()
    return stamp_from_seconds(stamp)


def _header(frame_id: str, stamp: StampLike) -> Header:
    return Header(stamp=_as_time(stamp), frame_id=frame_id)


def _byte_array(arr: np.ndarray) -> array.array:
    """The bytes of arr as array.array('B'), the type rclpy stores uint8[] in (one copy)."""
    out = array.array("B")
    out.frombytes(memoryview(np.ascontiguousarray(arr).reshape(-1)).cast("B"))
    return out


def _f64(values: np.ndarray) -> array.array:
    """A float64 array.array, the type rclpy stores double[] in (no per-element conversion)."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


# --- PointCloud2 -----------------------------------------------------------------------------
_FIELD_DTYPES = {
    PointField.INT8: "i1",
    PointField.UINT8: "u1",
    PointField.INT16: "i2",
    PointField.UINT16: "u2",
    PointField.INT32: "i4",
    PointField.UINT32: "u4",
    PointField.FLOAT32: "f4",
    PointField.FLOAT64: "f8",
}


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 colours -> (...) uint32 0x00RRGGBB (view as float32 for the PCL field)."""
    rgb = np.asarray(rgb)
    if rgb.shape[-1:] != (3,) or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (..., 3) uint8, got {rgb.shape} {rgb.dtype}")
    c = rgb.astype(np.uint32)
    return (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


def unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """(...) uint32 0x00RRGGBB (or its float32 bit pattern) -> (..., 3) uint8."""
    packed = np.asarray(packed)
    if packed.dtype.kind == "f":  # reinterpret the bits, in the array's own byte order
        packed = packed.view(packed.dtype.byteorder.replace("|", "=") + "u4")
    u = packed.astype(np.uint32)
    return np.stack([(u >> 16) & 0xFF, (u >> 8) & 0xFF, u & 0xFF], axis=-1).astype(np.uint8)


def cloud_to_msg(
    xyz: np.ndarray, rgb: np.ndarray | None, frame_id: str, stamp: StampLike
) -> PointCloud2:
    """PointCloud2 from xyz (N, 3) or organised (H, W, 3) and optional rgb uint8 of same shape.

    Non-finite points are kept (is_dense is then False), so organised clouds stay organised.
    """
    xyz = np.asarray(xyz)
    if xyz.ndim not in (2, 3) or xyz.shape[-1] != 3:
        raise ValueError(f"xyz must be (N, 3) or (H, W, 3), got shape {xyz.shape}")
    height, width = (1, xyz.shape[0]) if xyz.ndim == 2 else xyz.shape[:2]
    cols = 3 if rgb is None else 4
    pts = np.empty((height * width, cols), dtype="<f4")
    pts[:, :3] = xyz.reshape(-1, 3)
    fields = [
        PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, n in enumerate("xyz")
    ]
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape != xyz.shape:
            raise ValueError(f"rgb shape {rgb.shape} does not match xyz shape {xyz.shape}")
        pts.view("<u4")[:, 3] = pack_rgb(rgb).reshape(-1)
        fields.append(PointField(name="rgb", offset=12, datatype=PointField.FLOAT32, count=1))
    msg = PointCloud2(
        header=_header(frame_id, stamp),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=False,
        point_step=4 * cols,
        row_step=4 * cols * width,
        is_dense=bool(np.isfinite(xyz).all()),
    )
    msg.data = _byte_array(pts)
    return msg


def _cloud_dtype(msg: PointCloud2, names: Sequence[str], empty: bool = False) -> np.dtype:
    """A structured dtype of itemsize point_step reading `names` at their offsets (for an empty
    cloud, whose point_step publishers often leave 0, just wide enough for them)."""
    order = ">" if msg.is_bigendian else "<"
    by_name = {f.name: f for f in msg.fields}
    formats, offsets = [], []
    for name in names:
        f = by_name[name]
        code = _FIELD_DTYPES.get(f.datatype)
        if code is None:
            raise ValueError(f"PointCloud2 field {name!r} has unsupported datatype {f.datatype}")
        if f.count != 1:
            raise ValueError(f"PointCloud2 field {name!r} has count {f.count}, expected 1")
        if name in ("rgb", "rgba"):
            if code not in ("f4", "u4"):
                raise ValueError(f"PointCloud2 field {name!r} must be FLOAT32 or UINT32")
            code = "u4"  # same bytes; the float32 is only a container for the packed colour
        size = int(code[1])
        if f.offset + size > msg.point_step and not empty:
            raise ValueError(
                f"PointCloud2 field {name!r} (offset {f.offset}, {size} bytes) exceeds "
                f"point_step {msg.point_step}"
            )
        formats.append(order + code)
        offsets.append(f.offset)
    ends = [o + int(f[2]) for o, f in zip(offsets, formats, strict=True)]
    itemsize = max([msg.point_step, *ends]) if empty else msg.point_step
    return np.dtype(
        {"names": list(names), "formats": formats, "offsets": offsets, "itemsize": itemsize}
    )


def cloud_points(msg: PointCloud2, names: Sequence[str]) -> np.ndarray:
    """The named fields of every point, as a flat (height * width,) structured array."""
    h, w, step, row = msg.height, msg.width, msg.point_step, msg.row_step
    dt = _cloud_dtype(msg, names, empty=h * w == 0)
    if h * w == 0:
        return np.empty(0, dtype=dt)
    if row < w * step:
        raise ValueError(f"PointCloud2 row_step {row} < width {w} * point_step {step}")
    if len(msg.data) != row * h:
        raise ValueError(
            f"PointCloud2 data has {len(msg.data)} bytes, expected row_step * height = "
            f"{row} * {h} = {row * h}"
        )
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    pts = np.ndarray(shape=(h, w), dtype=dt, buffer=buf, strides=(row, step))
    return pts.reshape(-1)  # a view when rows are unpadded, else one copy


def msg_to_cloud(
    msg: PointCloud2, skip_nans: bool = True, max_abs: float | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """(xyz float64 (N, 3), rgb uint8 (N, 3) or None) from any PointCloud2 with x, y, z.

    Handles any field order and offsets, padding, either endianness and organised clouds
    (flattened row-major). Non-finite points are dropped unless skip_nans is False. rgb is read
    from an 'rgb' or 'rgba' field (PCL packed) and is None when the cloud has neither. With
    `max_abs` (e.g. MAX_CLOUD_COORD) a cloud with a finite coordinate beyond it is refused.
    """
    names = [f.name for f in msg.fields]
    missing = [n for n in "xyz" if n not in names]
    if missing:
        raise ValueError(f"PointCloud2 lacks field(s) {missing}; it has {names}")
    color = next((n for n in ("rgb", "rgba") if n in names), None)
    pts = cloud_points(msg, ["x", "y", "z"] + ([color] if color else []))
    with np.errstate(invalid="ignore"):  # signalling NaNs from foreign drivers
        xyz = structured_to_unstructured(pts[["x", "y", "z"]], dtype=np.float64)
    rgb = None
    if color:
        # the packed colour's bytes: B G R A little endian, A R G B big endian
        off = pts.dtype.fields[color][1]
        as_bytes = np.dtype(
            {"names": ["c"], "formats": [("u1", 4)], "offsets": [off], "itemsize": pts.itemsize}
        )
        rgb = np.ascontiguousarray(
            pts.view(as_bytes)["c"][:, [1, 2, 3] if msg.is_bigendian else [2, 1, 0]]
        )
    if skip_nans and not np.isfinite(xyz).all():
        keep = np.isfinite(xyz[:, 0] + xyz[:, 1] + xyz[:, 2])  # faster than .all(axis=1)
        xyz = np.compress(keep, xyz, axis=0)
        rgb = np.compress(keep, rgb, axis=0) if rgb is not None else None
    if max_abs is not None:
        with np.errstate(invalid="ignore"):
            far = np.abs(xyz) > max_abs  # NaN compares False: organised clouds keep them
        if far.any():
            n = int(far.any(axis=1).sum())
            raise ValueError(
                f"PointCloud2 has {n} point(s) beyond +-{max_abs:g} m (e.g. "
                f"{float(xyz[far][0]):g}): out of range for float32 geometry"
            )
    return xyz, rgb


# --- JointState ------------------------------------------------------------------------------
def joint_state_to_msg(
    names: Sequence[str],
    position: np.ndarray | None,
    velocity: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    stamp: StampLike = 0.0,
    frame_id: str = "",
) -> JointState:
    """JointState; each value array is (len(names),) or None (sent empty, as the spec allows)."""
    names = list(names)
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate joint names in {names}")
    msg = JointState(header=_header(frame_id, stamp), name=names)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values is None:
            continue
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(names),):
            raise ValueError(f"{field} has shape {values.shape}, expected ({len(names)},)")
        setattr(msg, field, _f64(values))
    return msg


def msg_to_joints(msg: JointState, expected_names: Sequence[str]) -> dict[str, np.ndarray | None]:
    """{'position', 'velocity', 'effort'}: float64 arrays in `expected_names` order, or None
    where the message leaves that field empty. The names must match as a set, exactly."""
    names = list(msg.name)
    if len(set(names)) != len(names):
        raise ValueError(f"JointState has duplicate names: {names}")
    expected, given = set(expected_names), set(names)
    unknown = [n for n in names if n not in expected]
    missing = [n for n in expected_names if n not in given]
    if unknown or missing:
        raise ValueError(f"JointState joint names: unknown {unknown}, missing {missing}")
    index = None if names == list(expected_names) else [names.index(n) for n in expected_names]
    out: dict[str, np.ndarray | None] = {}
    for field in ("position", "velocity", "effort"):
        values = np.frombuffer(getattr(msg, field), dtype=np.float64)
        if len(values) == 0:
            out[field] = None
            continue
        if len(values) != len(names):
            raise ValueError(f"JointState {field} has {len(values)} values for {len(names)} names")
        out[field] = values.copy() if index is None else values[index]
    return out


# --- command ---------------------------------------------------------------------------------
def _check_action(action: np.ndarray, names: Sequence[str]) -> np.ndarray:
    action = np.asarray(action, dtype=np.float64)
    if action.shape != (len(names),):
        raise ValueError(f"command has shape {action.shape}, expected ({len(names)},)")
    bad = ~np.isfinite(action) | (np.abs(action) > contract.COMMAND_LIMIT)
    if bad.any():
        wrong = {n: float(v) for n, v, b in zip(names, action, bad, strict=True) if b}
        raise ValueError(f"command values not finite or outside [-1, 1]: {wrong}")
    return action


def command_to_msg(
    action: np.ndarray, stamp: StampLike, names: Sequence[str] = contract.COMMAND_NAMES
) -> JointState:
    """The policy command: normalised action (8,) in [-1, 1], stamped with the answered cloud."""
    return joint_state_to_msg(names, _check_action(action, names), stamp=stamp)


def msg_to_command(
    msg: JointState, names: Sequence[str] = contract.COMMAND_NAMES
) -> tuple[np.ndarray, Time]:
    """(action float64 (8,) in `names` order, the answered cloud's stamp); validates it all."""
    position = msg_to_joints(msg, names)["position"]
    if position is None:
        raise ValueError("command JointState has no position values")
    return _check_action(position, names), _as_time(msg.header.stamp)


# --- observation -----------------------------------------------------------------------------
def _check_version(layout_version: str) -> str:
    if not isinstance(layout_version, str) or not layout_version.strip():
        raise ValueError(f"layout_version must be a non-empty str, got {layout_version!r}")
    return layout_version


def obs_to_msg(
    vec: np.ndarray, stamp: StampLike, layout_version: str, names: Sequence[str] = ()
) -> JointState:
    """The observation vector (D,), stamped with the cloud it was computed from; frame_id
    carries the layout version (e.g. obs_layout.VERSION), name optionally the entry names."""
    vec = np.asarray(vec)
    if vec.ndim != 1:
        raise ValueError(f"observation must be 1-D, got shape {vec.shape}")
    if names and len(names) != len(vec):
        raise ValueError(f"{len(names)} observation names for {len(vec)} values")
    msg = JointState(header=_header(_check_version(layout_version), stamp), name=list(names))
    msg.position = _f64(vec)
    return msg


def msg_to_obs(
    msg: JointState, expected_size: int, expected_version: str | None = None
) -> tuple[np.ndarray, Time, str]:
    """(vector float32 (expected_size,), cloud stamp, layout version); the vector must be finite
    and, if expected_version is given, of that layout version."""
    version = msg.header.frame_id
    if not version:
        raise ValueError("observation has no layout version (empty header.frame_id)")
    if expected_version is not None and version != expected_version:
        raise ValueError(f"observation layout version {version!r}, expected {expected_version!r}")
    vec = np.frombuffer(msg.position, dtype=np.float64)
    if len(vec) != expected_size:
        raise ValueError(f"observation has {len(vec)} values, expected {expected_size}")
    if not np.isfinite(vec).all():
        bad = np.flatnonzero(~np.isfinite(vec)).tolist()
        raise ValueError(f"observation has non-finite values at indices {bad}")
    with np.errstate(over="ignore"):  # checked after the cast: 1e39 is finite only as float64
        out = vec.astype(np.float32)
    far = ~(np.abs(out) <= MAX_OBS_ABS)
    if far.any():
        bad = np.flatnonzero(far).tolist()
        raise ValueError(
            f"observation has values beyond +-{MAX_OBS_ABS:g} (float32 overflow) at indices {bad}"
        )
    return out, _as_time(msg.header.stamp), version


def layout_to_msg(layout: Mapping[str, Any], names: Sequence[str] | None = None) -> String:
    """The latched layout message: JSON of the layout description (obs_layout.describe(): at
    least 'version' and 'size'), plus the entry names of the vector positions if given."""
    doc = dict(layout)
    if names is not None:
        doc["names"] = list(names)
    _check_layout(doc)
    return String(data=json.dumps(doc, separators=(",", ":")))


def msg_to_layout(msg: String) -> dict[str, Any]:
    """The layout description back from its message, validated like layout_to_msg."""
    try:
        doc = json.loads(msg.data)
    except json.JSONDecodeError as e:
        raise ValueError(f"observation layout is not JSON: {e}") from e
    return _check_layout(doc)


def _check_layout(doc: Any) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise ValueError(f"observation layout must be a JSON object, got {type(doc).__name__}")
    _check_version(doc.get("version"))
    size = doc.get("size")
    if isinstance(size, bool) or not isinstance(size, int) or size < 0:
        raise ValueError(f"observation layout 'size' must be an int >= 0, got {size!r}")
    names = doc.get("names")
    if names is not None and len(names) != size:
        raise ValueError(f"observation layout has {len(names)} names for size {size}")
    return doc


# --- poses -----------------------------------------------------------------------------------
def pose_to_msg(
    pos: np.ndarray, quat_wxyz: np.ndarray, frame_id: str, stamp: StampLike
) -> PoseStamped:
    """PoseStamped from a position (3,) and a unit quaternion (4,) in MuJoCo's w, x, y, z order."""
    p = np.asarray(pos, dtype=np.float64)
    q = np.asarray(quat_wxyz, dtype=np.float64)
    if p.shape != (3,) or q.shape != (4,):
        raise ValueError(f"pose needs pos (3,) and quat (4,), got {p.shape} and {q.shape}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError(f"pose is not finite: pos {p}, quat {q}")
    if abs(np.linalg.norm(q) - 1.0) > 1e-3:
        raise ValueError(f"quaternion {q} is not unit (norm {np.linalg.norm(q):.6f})")
    msg = PoseStamped(header=_header(frame_id, stamp))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = p.tolist()
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = q.tolist()
    return msg


def msg_to_pose(msg: PoseStamped) -> tuple[np.ndarray, np.ndarray]:
    """(pos (3,), quat_wxyz (4,)) float64; frame and stamp stay in msg.header."""
    p, o = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])


# --- markers ---------------------------------------------------------------------------------
KEYPOINT_COLOR = (0.1, 0.5, 1.0, 1.0)  # rgba
DISTANCE_COLOR = (1.0, 0.5, 0.0, 1.0)


def _points(a: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in a.tolist()]  # 16 key points, not a cloud


def keypoint_markers(
    kp: np.ndarray,
    nearest: np.ndarray,
    frame_id: str,
    stamp: StampLike,
    ns: str = "keypoints",
    radius: float = 0.008,
    line_width: float = 0.002,
) -> MarkerArray:
    """Key points (K, 3) as one SPHERE_LIST (id 0) and key point -> nearest cloud point
    segments as one LINE_LIST (id 1); rows with a non-finite nearest point get no segment."""
    kp = np.asarray(kp, dtype=np.float64)
    nearest = np.asarray(nearest, dtype=np.float64)
    if kp.ndim != 2 or kp.shape[1] != 3 or nearest.shape != kp.shape:
        raise ValueError(f"kp and nearest must both be (K, 3), got {kp.shape}, {nearest.shape}")
    spheres = Marker(header=_header(frame_id, stamp), ns=ns, id=0, type=Marker.SPHERE_LIST)
    spheres.pose.orientation.w = 1.0
    spheres.scale.x = spheres.scale.y = spheres.scale.z = 2.0 * radius
    spheres.color = ColorRGBA(
        r=KEYPOINT_COLOR[0], g=KEYPOINT_COLOR[1], b=KEYPOINT_COLOR[2], a=KEYPOINT_COLOR[3]
    )
    spheres.points = _points(kp)
    lines = Marker(header=_header(frame_id, stamp), ns=ns, id=1, type=Marker.LINE_LIST)
    lines.pose.orientation.w = 1.0
    lines.scale.x = line_width
    lines.color = ColorRGBA(
        r=DISTANCE_COLOR[0], g=DISTANCE_COLOR[1], b=DISTANCE_COLOR[2], a=DISTANCE_COLOR[3]
    )
    ok = np.isfinite(kp).all(axis=1) & np.isfinite(nearest).all(axis=1)
    segments = np.stack([kp[ok], nearest[ok]], axis=1).reshape(-1, 3)  # a0, b0, a1, b1, ...
    lines.points = _points(segments)
    return MarkerArray(markers=[spheres, lines])


# --- camera info -----------------------------------------------------------------------------
class Intrinsics(NamedTuple):
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


def intrinsics_from_fovy(width: int, height: int, fovy_deg: float) -> Intrinsics:
    """Pinhole intrinsics of a MuJoCo camera (square pixels, vertical field of view fovy)."""
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return Intrinsics(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def camera_info_to_msg(
    width: int,
    height: int,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    frame_id: str,
    stamp: StampLike = 0.0,
) -> CameraInfo:
    """CameraInfo of an ideal (undistorted, unrectified) pinhole camera."""
    if width <= 0 or height <= 0 or not (fx > 0 and fy > 0):
        raise ValueError(f"bad intrinsics: {width}x{height}, fx {fx}, fy {fy}")
    fx, fy, cx, cy = float(fx), float(fy), float(cx), float(cy)
    return CameraInfo(
        header=_header(frame_id, stamp),
        width=int(width),
        height=int(height),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def msg_to_intrinsics(msg: CameraInfo) -> Intrinsics:
    k = msg.k
    return Intrinsics(msg.width, msg.height, float(k[0]), float(k[4]), float(k[2]), float(k[5]))
