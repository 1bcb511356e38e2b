"""QoS profiles of the stack's topics, each chosen on purpose.

Compatibility rule of thumb (DDS request/offered): a RELIABLE publisher serves both reliable and
best-effort subscribers, a BEST_EFFORT publisher only best-effort ones; a TRANSIENT_LOCAL
publisher serves both durabilities, a VOLATILE one only volatile subscribers.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from grasp_msgs_py import contract

# Clouds: a late cloud is worthless and a retransmitted 50-100 KB one delays the next; depth 2
# lets a subscriber that is mid-callback still get the newest.
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# Commands: each one answers one cloud; losing it stalls lockstep, so deliver every one.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Observations: the policy must see every one (one command per observation), small messages.
OBSERVATION_QOS = COMMAND_QOS

# Observation layout: published once per layout version; late joiners must still get it.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Subscriptions to latched topics: several publishers' latched messages (a restarted node's,
# a second publisher's) can arrive together when a subscriber joins; with depth 1 the reader
# would keep only one of them, so subscribers keep 10 (compatible with LATCHED_QOS writers).
LATCHED_SUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Joint states, poses, camera info, markers: reliable publishers are compatible with the
# default (reliable) subscriptions of robot_state_publisher and RViz and with best-effort ones.
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Observers that must see every message of a reliable stream (the hostile tests' harness, the
# soak's watch): a deep reader history, so that a process starved of CPU for a while (node
# start-ups on two cores) does not lose a command and take its cloud for an unanswered one.
WATCH_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# /clock: only the newest time matters; rclpy's TimeSource subscribes best effort, depth 1.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# Tools (echo, hz) when nothing is known about the publishers: best effort + volatile match
# every publisher.
ANY_PUBLISHER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

TOPIC_QOS: dict[str, QoSProfile] = {
    contract.JOINT_STATES: STATE_QOS,
    **{t: SENSOR_QOS for t in contract.CAMERA_POINTS},
    **{t: STATE_QOS for t in contract.CAMERA_INFO},
    contract.PALM_POSE: STATE_QOS,
    contract.OBJECT_POSE: STATE_QOS,
    contract.OBSERVATION: OBSERVATION_QOS,
    contract.OBSERVATION_LAYOUT: LATCHED_QOS,
    contract.DOWNSAMPLED_POINTS: SENSOR_QOS,
    contract.KEYPOINT_MARKERS: STATE_QOS,
    contract.COMMAND: COMMAND_QOS,
    contract.CLOCK: CLOCK_QOS,
    contract.OBJECT_INFO: LATCHED_QOS,
    contract.CONTACT_STATE: STATE_QOS,
}


def compatible_qos(publisher_qos: Iterable[QoSProfile], depth: int = 10) -> QoSProfile:
    """The strongest subscription QoS every given publisher can serve (as `ros2 topic echo`).

    Reliable only if all publishers are reliable, transient local only if all are (so a tool
    still receives a latched message); with no publishers known: best effort, volatile.
    """
    profiles = list(publisher_qos)
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
