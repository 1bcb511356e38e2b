"""Stopping a node on Ctrl-C without interrupting rclpy in the middle of its own code.

rclpy's SIGINT handler shuts the context down, which ends `rclpy.spin` with an
ExternalShutdownException, and then chains to the Python handler installed before it. Python's
default one raises KeyboardInterrupt in the main thread wherever it is: inside rclpy's pybind11
code that came out of `rclpy.spin` as a RuntimeError ("Unable to convert call argument '0' to
Python object"), and it could leave the node marked in use, so that `destroy_node` waited for
ever (`destroy_when_not_in_use`; perception_node, SIGKILLed at a test's teardown in about 1 of
8 runs). `init()` installs a handler that records the stop and raises KeyboardInterrupt only
while rclpy is not up yet (start-up, when nothing else would stop the process); once it is,
rclpy's own shutdown ends the spin. `requested()` tells a main that a stop was asked for, so it
exits 0 on that and 1 on a real failure.

rclpy's shutdown itself can still hang now and then (a spin that a signal does not wake, a
destroy that waits for a use that never ends: seen in a bare relay of the latency benchmark), so
a stop request also arms a deadline: a process still alive STOP_DEADLINE_S after it says so on
stderr and exits 0 (it was asked to stop), instead of waiting for a SIGKILL.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

STOP_DEADLINE_S = 3.0  # s from a stop request to a forced exit (grasp_launch waits 5 s)
_requested = threading.Event()
_rclpy_up = threading.Event()  # rclpy.init has run: its SIGINT handler stops the spin


def watch_sigint() -> None:
    """Record SIGINT; raise KeyboardInterrupt for it until `init` has brought rclpy up. Call
    before `rclpy.init`: rclpy's own handler chains to the one installed before it."""

    def handler(signum, frame):
        first = not _requested.is_set()
        _requested.set()
        if first:
            _arm_deadline()
        if not _rclpy_up.is_set():
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def _arm_deadline() -> None:
    def force_exit() -> None:
        try:  # stderr may be gone (a parent that died first): exit all the same
            print(
                f"{os.path.basename(sys.argv[0])}: shutdown did not finish within "
                f"{STOP_DEADLINE_S:g} s of the stop request; exiting",
                file=sys.stderr,
                flush=True,
            )
        finally:
            os._exit(0)

    timer = threading.Timer(STOP_DEADLINE_S, force_exit)
    timer.daemon = True
    timer.start()


def init(args: list[str] | None = None) -> None:
    """`rclpy.init(args=args)` with SIGINT watched (see the module docstring)."""
    import rclpy

    watch_sigint()
    rclpy.init(args=args)
    _rclpy_up.set()


def requested() -> bool:
    """A stop was asked for: SIGINT arrived, or the context is already shut down."""
    import rclpy

    return _requested.is_set() or not rclpy.ok()
