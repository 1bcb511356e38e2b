"""The stack's wire contract: topic and service names, types, frames, rates and the DDS env.

No ROS imports here, so ROS-free cores (the MuJoCo simulator core, perception maths, training)
can import the names without rclpy. The converters in `convert` and the QoS profiles in `qos`
are the other two halves of the contract.

Data flow (one policy period, lockstep or free-running):

    sim --/grasp/camera_{1,2}/points (stamp t)--> perception --/grasp/observation (stamp t)-->
    policy --/grasp/command (stamp t)--> sim

Every message derived from a cloud carries that cloud's header.stamp unchanged, so the sim can
tell which observation a command answers (exact equality of the stamps, see
`convert.stamp_to_ns`). All nodes run on simulated time (`use_sim_time`, the sim publishes
/clock).

Message types (why: see `convert`):
- command: sensor_msgs/JointState, name = COMMAND_NAMES, position = normalised action in
  [-1, 1]; header.stamp = the answered cloud's stamp; header.frame_id empty, or HOLD_FRAME for
  a hold that answers no cloud.

Names: the constants are the names in the root namespace; the nodes create every topic and
service relative (nodekit.relative), so a stack started in /robot1 uses /robot1/grasp/... and
/robot1/joint_states. Time: see time_rule (the rule every node follows).
- observation: sensor_msgs/JointState, position = the observation vector, header.stamp = the
  cloud's stamp, header.frame_id = the layout version (obs_layout.VERSION); the layout (JSON
  of obs_layout.describe() plus entry names) comes once, latched, on /grasp/observation_layout
  as std_msgs/String.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from grasp_msgs_py import actions, hand

# --- topics ----------------------------------------------------------------------------------
NAMESPACE = "/grasp"
JOINT_STATES = "/joint_states"  # the standard name: robot_state_publisher and RViz find it as is
CAMERA_NAMES = ("camera_1", "camera_2")
CAMERA_POINTS = tuple(f"{NAMESPACE}/{c}/points" for c in CAMERA_NAMES)
CAMERA_INFO = tuple(f"{NAMESPACE}/{c}/camera_info" for c in CAMERA_NAMES)
PALM_POSE = f"{NAMESPACE}/palm_pose"
OBJECT_POSE = f"{NAMESPACE}/object_pose"  # ground truth, for debugging and evaluation only
OBSERVATION = f"{NAMESPACE}/observation"
OBSERVATION_LAYOUT = f"{NAMESPACE}/observation_layout"  # latched: JSON of the layout
DOWNSAMPLED_POINTS = f"{NAMESPACE}/downsampled_points"  # the fused cloud perception uses
KEYPOINT_MARKERS = f"{NAMESPACE}/keypoint_markers"
COMMAND = f"{NAMESPACE}/command"
CLOCK = "/clock"

# --- debug and episode topics (std_msgs/String JSON) -----------------------------------------
OBJECT_INFO = f"{NAMESPACE}/object_info"  # latched: the episode's object, colour and start
CONTACT_STATE = f"{NAMESPACE}/contact_state"  # per control step: contacts, secured flag
STATS = "~/stats"  # per node: JSON of its counters, every stats_period_s (wall time)

# --- services: typed arguments as rcl_interfaces/srv/SetParameters (see services.py) ---------
SRV_RESET = f"{NAMESPACE}/reset"  # new episode: object, pose, seed, motion, initial state
SRV_DISTURB = f"{NAMESPACE}/disturb"  # push, force for a duration, teleport
SRV_LIFT_TEST = f"{NAMESPACE}/lift_test"  # the lift or shake test; reason: its JSON result
SRV_STEP = f"{NAMESPACE}/step"  # std_srvs/Trigger, lockstep: advance one policy period

TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    **{t: "sensor_msgs/msg/PointCloud2" for t in CAMERA_POINTS},
    **{t: "sensor_msgs/msg/CameraInfo" for t in CAMERA_INFO},
    PALM_POSE: "geometry_msgs/msg/PoseStamped",
    OBJECT_POSE: "geometry_msgs/msg/PoseStamped",
    OBSERVATION: "sensor_msgs/msg/JointState",
    OBSERVATION_LAYOUT: "std_msgs/msg/String",
    DOWNSAMPLED_POINTS: "sensor_msgs/msg/PointCloud2",
    KEYPOINT_MARKERS: "visualization_msgs/msg/MarkerArray",
    COMMAND: "sensor_msgs/msg/JointState",
    CLOCK: "rosgraph_msgs/msg/Clock",
    OBJECT_INFO: "std_msgs/msg/String",
    CONTACT_STATE: "std_msgs/msg/String",
}
SERVICE_TYPES: dict[str, str] = {
    SRV_RESET: "rcl_interfaces/srv/SetParameters",
    SRV_DISTURB: "rcl_interfaces/srv/SetParameters",
    SRV_LIFT_TEST: "rcl_interfaces/srv/SetParameters",
    SRV_STEP: "std_srvs/srv/Trigger",
}

# --- frames (REP 103 / REP 105; see hand.py for the hand's own frames) -----------------------
WORLD_FRAME = "world"
WRIST_FRAME = "wrist"
PALM_FRAME = "palm"
OBJECT_FRAME = "object"
CAMERA_FRAMES = tuple(f"{c}_optical" for c in CAMERA_NAMES)  # z forward, x right, y down
LINK_FRAMES = tuple(link.name for link in hand.LINKS)
DOWNSAMPLED_FRAME = WORLD_FRAME  # both cameras fused, so in a common frame
MARKER_FRAME = WORLD_FRAME

# --- joints and command ----------------------------------------------------------------------
JOINT_NAMES = hand.ALL_JOINTS  # order of /joint_states
COMMAND_NAMES = actions.ACTION_NAMES  # order of /grasp/command (the policy action)
COMMAND_LIMIT = 1.0  # command positions are normalised actions in [-1, 1]
# header.frame_id of the policy's hold commands (wrist stopped, fingers held, stamped with the
# clock while no observation comes): they answer no cloud, so a lockstep simulator never
# advances on them and the watchdog, not the hold, decides how long the wrist stays still
HOLD_FRAME = "hold"

# --- timing: the one definition of the physics step, the substeps and the policy rate --------
PHYSICS_DT = 0.002  # s: MuJoCo's timestep (the scene's MJCF), the PD layer's 500 Hz
N_SUBSTEPS = 20  # physics steps per control period (default of SimConfig and EnvConfig)
EPISODE_S = 8.0  # s of interaction per episode (the paper's), before the lift test

# --- rates (Hz) ------------------------------------------------------------------------------
POLICY_RATE_HZ = 1.0 / (PHYSICS_DT * N_SUBSTEPS)  # 25 Hz: one command per cloud
CLOUD_RATE_HZ = POLICY_RATE_HZ  # depth cameras; one cloud per policy step
JOINT_STATE_RATE_HZ = 100.0  # joint states and palm/object poses
CLOCK_RATE_HZ = 100.0  # /clock granularity: 10 ms, fine enough for 25 Hz timers on sim time

# --- DDS environment -------------------------------------------------------------------------
DOMAIN_ID_RANGE = (0, 101)  # the ids that are safe on every OS (ROS 2 docs, "ROS_DOMAIN_ID")
_BOOTSTRAP_FLAG = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def ros_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """A full environment for a child ROS process that talks DDS on this machine only.

    Starts from `base` (default: os.environ) and sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    and ROS_DOMAIN_ID; it drops the ROS wheels' bootstrap flag so the child (started with the
    venv's python, sys.executable) re-executes itself with its own LD_LIBRARY_PATH, and drops
    static peers and the deprecated ROS_LOCALHOST_ONLY, which could override the range.
    """
    lo, hi = DOMAIN_ID_RANGE
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not lo <= domain_id <= hi:
        raise ValueError(f"ROS domain id must be an int in [{lo}, {hi}], got {domain_id!r}")
    env = dict(os.environ if base is None else base)
    for key in (_BOOTSTRAP_FLAG, "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(key, None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def apply_ros_env(domain_id: int) -> None:
    """Make this (already bootstrapped) process localhost-only on `domain_id`; call before
    rclpy.init. Unlike `ros_env` it keeps the bootstrap flag: this process has its paths."""
    env = ros_env(domain_id)
    for key in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        os.environ.pop(key, None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
