"""The stack's rule for time, as plain functions (no ROS import; the nodes apply it with rclpy's
clock and its jump callbacks). The full statement is docs/ros_interface.md, "The time rule".

- The simulator owns the clock: /clock is its simulated time, every message derived from one
  instant carries that instant's stamp, and the other nodes run on it (use_sim_time).
- A stamp more than the tolerance (a declared parameter, by default one watchdog period =
  WATCHDOG_PERIODS control periods) *ahead of* the clock is dropped ("future_stamp"), one more
  than that *behind* it is dropped ("old_stamp"): neither can reach the nodes' state, so no
  message can make a node drop the valid input that follows it. Until the first /clock message
  arrives the clock is unknown and only the order checks apply; when it arrives, state that is
  ahead of it is cleared (`ahead_of`).
- Within one timeline stamps only go forward: an input older than the newest one processed is
  dropped ("late"); an equal one is a re-published frame and gets the same answer again.
- The clock jumping back (a restarted simulator) starts a new timeline: everything remembered by
  stamp is forgotten, and what comes next is judged against the new clock.
- A new episode's latched object info reaches every partner before the episode's first frame
  (a lockstep simulator waits for the readers' acknowledgements, bounded).
- A partner that disappears is waited for no longer than one watchdog period of simulated time
  (the simulator then holds the wrist); one that comes back gets the latched topics again
  (object info, observation layout) and is followed from its first message.
"""

from __future__ import annotations

from dataclasses import dataclass

from grasp_msgs_py import contract

NS = 1_000_000_000
CONTROL_PERIOD_S = 1.0 / contract.POLICY_RATE_HZ  # one cloud, one observation, one command
WATCHDOG_PERIODS = 5
WATCHDOG_S = WATCHDOG_PERIODS * CONTROL_PERIOD_S  # 0.2 s of simulated time

FUTURE, OLD, LATE, REPEATED = "future_stamp", "old_stamp", "late", "repeated"


def skew(stamp_ns: int, now_ns: int | None, tolerance_ns: int) -> str | None:
    """FUTURE when `stamp_ns` is more than `tolerance_ns` ahead of the clock `now_ns`, OLD when
    more than that behind it, else None; None too while the clock is unknown (now_ns None)."""
    if now_ns is None:
        return None
    if stamp_ns > now_ns + tolerance_ns:
        return FUTURE
    if stamp_ns < now_ns - tolerance_ns:
        return OLD
    return None


def ahead_of(stamp_ns: int | None, now_ns: int | None, tolerance_ns: int) -> bool:
    """State remembered at `stamp_ns` is ahead of the clock by more than the tolerance (it came
    from a future stamp while the clock was unknown, or from a timeline that ended)."""
    return stamp_ns is not None and now_ns is not None and stamp_ns > now_ns + tolerance_ns


@dataclass
class Timeline:
    """The newest stamp processed on one input stream, with the rule's checks.

    `check(ns, now)` says why an input at `ns` is dropped (FUTURE, OLD, LATE), REPEATED for the
    newest stamp again, or None for a new one; `accept(ns)` records a processed one; `restart()`
    forgets the timeline (the clock jumped back); `clock(now)` clears a newest stamp that is
    ahead of the clock (True if it did)."""

    tolerance_ns: int
    last_ns: int = -1

    def check(self, ns: int, now_ns: int | None) -> str | None:
        why = skew(ns, now_ns, self.tolerance_ns)
        if why is not None:
            return why
        if ns == self.last_ns:
            return REPEATED
        if ns < self.last_ns:
            return LATE
        return None

    def accept(self, ns: int) -> None:
        self.last_ns = max(self.last_ns, ns)

    def restart(self) -> None:
        self.last_ns = -1

    def clock(self, now_ns: int | None) -> bool:
        if ahead_of(self.last_ns if self.last_ns >= 0 else None, now_ns, self.tolerance_ns):
            self.restart()
            return True
        return False


def command_age_ok(stamp_ns: int, now_ns: int, timeout_ns: int) -> str | None:
    """The simulator's check of a command stamp against its own time: FUTURE when it answers a
    cloud that was never published (ahead of the clock), OLD when it answers one older than the
    watchdog bound, else None."""
    if stamp_ns > now_ns:
        return FUTURE
    if now_ns - stamp_ns > timeout_ns:
        return OLD
    return None


def effective_command_timeout(timeout_s: float, cloud_every: int) -> float:
    """The watchdog bound the simulator uses: the parameter, but at least one cloud period plus
    one control period (with clouds every k periods a fresh command is k periods old)."""
    return max(float(timeout_s), (cloud_every + 1) * CONTROL_PERIOD_S)
