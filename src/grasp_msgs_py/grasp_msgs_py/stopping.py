"""Telling a requested stop from a failure in a node's `main`.

Ctrl-C (SIGINT, also what `grasp_launch` and the tests send first) raises KeyboardInterrupt in
the main thread wherever it is; inside rclpy's pybind11 code it can come out of `rclpy.spin` as a
RuntimeError instead ("Unable to convert call argument '0' to Python object"), before the
context is shut down. `watch_sigint()` records the signal, so `main` exits 0 on that, and 1 on
a real failure.
"""

from __future__ import annotations

import signal
import threading

_requested = threading.Event()


def watch_sigint() -> None:
    """Record SIGINT, then raise KeyboardInterrupt as Python's default handler does. Call before
    `rclpy.init`: rclpy's own handler chains to the one installed before it."""

    def handler(signum, frame):
        _requested.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def requested() -> bool:
    """A stop was asked for: SIGINT arrived, or the context is already shut down."""
    import rclpy

    return _requested.is_set() or not rclpy.ok()
