"""Wall time of the lockstep control periods, measured by the simulator itself.

A lockstep period is the simulator's own work (stepping, publishing the frame) followed by
its wait for the command that answers the frame (perception, policy and the transport between
them). A period whose wall time exceeds the watchdog period would have been held had the
clock been running, so it is a stall of the stack; the split says whose. Measured here rather
than by an observer, whose own pauses would read as the stack's."""

from __future__ import annotations

from collections import deque
from collections.abc import Hashable


class PeriodTiming:
    """Per period: `begin(now, key)` when a period starts, `end(now)` when its frame is out.
    A period is timed from one begin to the next only when both carry the same key (the same
    episode, running): a reset, the interaction's end or a lift test are not periods of it.
    Times are `time.monotonic()` seconds (system-wide: another process can place them)."""

    def __init__(self, bound_s: float, keep: int = 50) -> None:
        self.bound_s = bound_s
        self.timed = 0
        self.slow = 0
        self.slow_waiting = 0
        self.max_ms = {"period": 0.0, "work": 0.0, "wait": 0.0}
        self.recent: deque[dict] = deque(maxlen=keep)
        self._key: Hashable = None
        self._begin: float | None = None
        self._end: float | None = None

    def begin(self, now: float, key: Hashable, sim_s: float) -> None:
        ended = self._begin is not None and self._end is not None
        if key is not None and key == self._key and ended:
            work, wait = self._end - self._begin, now - self._end
            self.timed += 1
            for name, s in (("period", work + wait), ("work", work), ("wait", wait)):
                self.max_ms[name] = max(self.max_ms[name], s * 1e3)
            if work + wait > self.bound_s:
                self.slow += 1
                self.slow_waiting += wait > work
                self.recent.append(
                    {
                        "wall": round(self._begin, 4),
                        "sim_s": round(sim_s, 3),
                        "work_ms": round(work * 1e3, 1),
                        "wait_ms": round(wait * 1e3, 1),
                    }
                )
        self._key, self._begin, self._end = key, now, None

    def end(self, now: float) -> None:
        if self._begin is not None:
            self._end = now

    def stop(self) -> None:
        """The periods stop (a reset, the interaction's end): the next begin times nothing."""
        self._key = self._begin = self._end = None

    def as_dict(self) -> dict:
        return {
            "periods_timed": self.timed,
            "slow_periods": self.slow,
            "slow_periods_waiting": self.slow_waiting,
            **{f"{k}_wall_max_ms": round(v, 1) for k, v in self.max_ms.items()},
            "slow_recent": list(self.recent),
        }
