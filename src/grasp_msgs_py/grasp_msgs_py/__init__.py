"""grasp_msgs_py: the stack's contract in Python, on standard ROS 2 message types only.

- `hand`: the Barrett hand's dimensions, joints, motors, limits and key points (no ROS).
- `contract`: topic/service names and types, frames, rates, the localhost DDS env (no ROS).
- `qos`: the QoS profile of every topic (imports rclpy).
- `convert`: numpy <-> message converters (imports the message packages).
- `topic_tool`: a small `ros2 topic` stand-in (list, echo, hz).

This file imports nothing, so ROS-free code can use `hand` and `contract` without rclpy.
"""
