"""rclpy's MultiThreadedExecutor without its busy re-submission of waiting callbacks.

In rclpy 7.1 (Jazzy) every ready callback becomes a task that the spinning thread hands to the
thread pool, and the next `wait_for_ready_callbacks` yields every task that is neither
executing nor done, including one still queued in the pool: the spinning thread submits it
again and again without waiting, holding the interpreter that the pool's threads need to start
it (ros2/rclpy#1452; fixed upstream in ros2/rclpy#1547, not in the Jazzy wheels). In the
simulator that is where a lockstep command waited: in a traced soak, 51 of 55 periods slower
than the watchdog spent 180-500 ms between the policy publishing the command and the
simulator's callback taking it, while every other hop took under 10 ms (docs/ros_interface.md).

`PoolExecutor` submits a callback once and waits until a pool thread has started it before it
looks for more work, so a queued task is never yielded again; a callback still runs beside a
long one in another callback group (a reset processing a mesh), which is why the simulator has
a pool at all.
"""

from __future__ import annotations

import threading

from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    MultiThreadedExecutor,
    ShutdownException,
    TimeoutException,
)

START_WAIT_S = 1.0  # a pool whose threads are all busy longer than this: look for work anyway


class PoolExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor that submits each ready callback once (see the module)."""

    def __init__(self, num_threads: int = 2, *, context=None) -> None:
        super().__init__(num_threads=num_threads, context=context)
        self.submitted = 0  # callbacks handed to the pool (a test reads it)

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        try:
            task, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (
            ExternalShutdownException,
            ShutdownException,
            TimeoutException,
            ConditionReachedException,
        ):
            return
        started = threading.Event()

        def run() -> None:
            started.set()
            task()

        self.submitted += 1
        self._executor.submit(run)
        started.wait(START_WAIT_S)
        # the base class's bookkeeping: a finished task's exception surfaces here
        self._futures.append(task)
        for done in [f for f in self._futures if f.done()]:
            self._futures.remove(done)
            done.result()
