"""A node's main tells a requested stop (SIGINT) from a failure (grasp_msgs_py.stopping), and a
Ctrl-C once rclpy is up does not interrupt rclpy's code: rclpy's shutdown ends the spin."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from grasp_msgs_py import contract, stopping


def test_sigint_before_rclpy_is_up_is_recorded_and_interrupts(monkeypatch):
    armed = []  # the deadline's forced exit would end this test process: recorded instead
    monkeypatch.setattr(stopping, "_arm_deadline", lambda: armed.append(1))
    old = signal.getsignal(signal.SIGINT)
    try:
        stopping.watch_sigint()
        assert not stopping._requested.is_set()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
        assert stopping.requested() and armed == [1]
    finally:
        signal.signal(signal.SIGINT, old)
        stopping._requested.clear()


def test_sigint_once_rclpy_is_up_ends_the_spin_without_an_exception_inside_it():
    """In a child process (it owns its signals): init, spin a node with a busy timer, SIGINT
    from a thread; the spin must end by rclpy's shutdown (ExternalShutdownException), the stop
    be recorded, and destroy_node return."""
    code = textwrap.dedent("""
        import os, signal, threading
        import rclpy
        from rclpy.executors import ExternalShutdownException
        from grasp_msgs_py import stopping
        stopping.init(None)
        node = rclpy.create_node("stopping_test")
        node.create_timer(0.001, lambda: sum(range(1000)))
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        try:
            rclpy.spin(node)
            print("returned")
        except ExternalShutdownException:
            print("external shutdown")
        except KeyboardInterrupt:
            print("keyboard interrupt")
        print("requested", stopping.requested())
        node.destroy_node()
        rclpy.try_shutdown()
        print("destroyed")
    """)
    env = contract.ros_env(88)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.split()
    assert "keyboard" not in lines and "requested True" in out.stdout, out.stdout
    assert out.stdout.strip().endswith("destroyed"), out.stdout


def test_a_shutdown_that_hangs_after_a_stop_request_ends_within_the_deadline():
    """A main that never returns after SIGINT (as rclpy's shutdown sometimes does) still exits,
    0, about STOP_DEADLINE_S later, saying why on stderr."""
    code = textwrap.dedent("""
        import os, signal, threading, time
        import rclpy
        from grasp_msgs_py import stopping
        stopping.init(None)
        threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        while True:  # a shutdown that never finishes
            time.sleep(0.05)
    """)
    t0 = __import__("time").monotonic()
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=contract.ros_env(88),
        capture_output=True,
        text=True,
        timeout=60,
    )
    took = __import__("time").monotonic() - t0
    assert out.returncode == 0, out.stdout + out.stderr
    assert "shutdown did not finish within 3 s" in out.stderr, out.stderr
    assert took < 30, took
    # with its stderr gone (a parent that died first), the message fails but the exit does not
    p = subprocess.Popen(
        [sys.executable, "-c", code], env=contract.ros_env(88), stderr=subprocess.PIPE
    )
    p.stderr.close()
    assert p.wait(timeout=60) == 0
