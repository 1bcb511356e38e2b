"""The simulator's executor (grasp_msgs_py.executors.PoolExecutor): each ready callback is handed
to the pool once, a callback in one group runs beside a long one in another, and a callback's
exception surfaces from the spin. A node in this process only (no other process on its domain)."""

from __future__ import annotations

import threading
import time

import pytest
from ros_domain import set_ros_domain

DOMAIN_ID = 70
GUARD_S = 30.0  # hang guard (wall s)


@pytest.fixture
def node():
    import rclpy
    from rclpy.node import Node

    with pytest.MonkeyPatch.context() as mp:
        set_ros_domain(mp, DOMAIN_ID)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        n = Node("executor_test", context=ctx)
        try:
            yield n
        finally:
            n.destroy_node()
            rclpy.try_shutdown(context=ctx)


def test_each_callback_is_submitted_once_and_runs_beside_a_long_one(node) -> None:
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

    from grasp_msgs_py.executors import PoolExecutor

    runs = {"fast": 0, "slow": 0, "fast_during_slow": 0}
    in_slow = threading.Event()

    def fast() -> None:
        runs["fast"] += 1
        runs["fast_during_slow"] += in_slow.is_set()

    def slow() -> None:
        in_slow.set()
        time.sleep(0.3)  # a reset processing a mesh, in its own group
        in_slow.clear()
        runs["slow"] += 1

    node.create_timer(0.002, fast, callback_group=MutuallyExclusiveCallbackGroup())
    node.create_timer(0.5, slow, callback_group=MutuallyExclusiveCallbackGroup())
    ex = PoolExecutor(num_threads=2, context=node.context)
    ex.add_node(node)
    stop = threading.Event()

    def busy() -> None:  # a Python thread that wants the interpreter, as the sim loop does
        while not stop.is_set():
            sum(range(1000))

    t = threading.Thread(target=busy, daemon=True)
    t.start()
    t0 = time.monotonic()
    try:
        while runs["slow"] < 2:
            assert time.monotonic() - t0 < GUARD_S, runs
            ex.spin_once(timeout_sec=0.1)
    finally:
        stop.set()
        ex.shutdown()
    assert runs["fast_during_slow"] > 0, runs
    # a task queued in the pool is never yielded and submitted again (rclpy 7.1's loop does)
    assert ex.submitted <= runs["fast"] + runs["slow"] + 2, (ex.submitted, runs)


def test_a_callback_exception_surfaces_from_the_spin(node) -> None:
    from grasp_msgs_py.executors import PoolExecutor

    def fail() -> None:
        raise RuntimeError("callback failed")

    node.create_timer(0.01, fail)
    ex = PoolExecutor(num_threads=2, context=node.context)
    ex.add_node(node)
    t0 = time.monotonic()
    try:
        with pytest.raises(RuntimeError, match="callback failed"):
            while True:
                assert time.monotonic() - t0 < GUARD_S
                ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
