"""The StackClient (the launcher's, the tests' and the soak's view of a stack) keeps its spin
thread through an entity destroyed while the thread builds a wait set: rclpy then raises
InvalidHandle in that thread (seen when a test destroys its publishers mid-run), and a dead
spin thread silences every topic and service of the client."""

from __future__ import annotations

import time

import pytest
from ros_domain import set_ros_domain

from grasp_bringup.stack_client import StackClient
from grasp_msgs_py import qos

DOMAIN_ID = 94


@pytest.fixture()
def client(monkeypatch):
    set_ros_domain(monkeypatch, DOMAIN_ID)
    c = StackClient(domain_id=DOMAIN_ID, name="stack_client_test")
    yield c
    c.close()


def test_spin_thread_survives_an_invalid_handle(client) -> None:
    from rclpy._rclpy_pybind11 import InvalidHandle
    from std_msgs.msg import String

    got: list[str] = []
    client.node.create_subscription(String, "/echo", lambda m: got.append(m.data), qos.STATE_QOS)
    pub = client.node.create_publisher(String, "/echo", qos.STATE_QOS)
    real, raised = client._executor.spin_once, []

    def spin_once(timeout_sec=None):
        if not raised:  # as rclpy does when a publisher is destroyed meanwhile
            raised.append(True)
            raise InvalidHandle("cannot use Destroyable because destruction was requested")
        return real(timeout_sec)

    client._executor.spin_once = spin_once
    deadline = time.monotonic() + 10.0
    while not raised:
        assert time.monotonic() < deadline, "the spin thread never called spin_once"
        time.sleep(0.01)
    while not got:
        assert time.monotonic() < deadline, "nothing received after the invalid handle"
        assert client._thread.is_alive(), "the spin thread died"
        pub.publish(String(data="after"))
        time.sleep(0.05)
    assert client.handles_lost == 1
