"""Shared by the node tests: this process's ROS environment for one test-specific domain."""

from __future__ import annotations

import pytest

from grasp_msgs_py import contract


def set_ros_domain(mp: pytest.MonkeyPatch, domain: int) -> None:
    """The ROS_* variables of `contract.ros_env(domain)` (its domain ID, localhost-only
    discovery) set through `mp`, so that they are undone with it."""
    for k, v in contract.ros_env(domain).items():
        if k.startswith("ROS_"):
            mp.setenv(k, v)
