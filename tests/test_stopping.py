"""A node's main tells a requested stop (SIGINT) from a failure (grasp_msgs_py.stopping)."""

from __future__ import annotations

import os
import signal

import pytest

from grasp_msgs_py import stopping


def test_sigint_is_recorded_and_still_interrupts():
    old = signal.getsignal(signal.SIGINT)
    try:
        stopping.watch_sigint()
        assert not stopping._requested.is_set()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
        assert stopping.requested()
    finally:
        signal.signal(signal.SIGINT, old)
        stopping._requested.clear()
