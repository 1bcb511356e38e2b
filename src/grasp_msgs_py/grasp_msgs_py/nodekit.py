"""What the three nodes do the same way on ROS: parameter descriptors, ~/stats and /diagnostics,
`main` (--help without starting a node, one clear line and exit 1 for a start-up error, exit 0
on Ctrl-C or SIGTERM), the simulator's clock and its jumps, warnings about parameters nobody
declared, relative names.

The time rule itself (what a stamp ahead of or behind the clock means) is `time_rule`, ROS-free.
"""

from __future__ import annotations

import difflib
import gc
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from grasp_msgs_py import time_rule

DIAGNOSTICS = "/diagnostics"  # the standard aggregator topic (one per ROS graph, by convention)
HARDWARE_ID = "grasp_stack"


def relative(name: str) -> str:
    """The contract's name as a relative one ("/grasp/observation" -> "grasp/observation"):
    it resolves to the same name in the root namespace and to /robot1/grasp/observation for a
    node started in /robot1. /clock stays absolute (rclpy's TimeSource subscribes to "/clock";
    a namespaced stack remaps it, see grasp_bringup.processes.namespace_args)."""
    return name if name == "/clock" else name.lstrip("/")


def now_ns(node: Any) -> int | None:
    """The simulator's clock in ns as the node sees it (use_sim_time), None while no /clock
    message has arrived yet (rclpy's ROS time is then 0) and None without use_sim_time: the
    system clock says nothing about simulated stamps, so only the order checks apply."""
    clock = node.get_clock()
    if not getattr(clock, "ros_time_is_active", False):
        return None
    ns = clock.now().nanoseconds
    return ns if ns > 0 else None


def on_clock_jump(node: Any, callback: Callable[[int, int | None], None]) -> Any:
    """Call `callback(delta_ns, now_ns)` after the node's clock jumped back (any amount: the
    simulator restarted), forward by more than one watchdog period (the atomic lift test, a
    first /clock after a restart), or was switched to simulated time. Keep the returned handle:
    the callback lives as long as it does. Runs in the executor thread that handles /clock."""
    from rclpy.clock import JumpThreshold
    from rclpy.duration import Duration

    threshold = JumpThreshold(
        min_forward=Duration(nanoseconds=int(time_rule.WATCHDOG_S * time_rule.NS)),
        min_backward=Duration(nanoseconds=-1),
        on_clock_change=True,
    )

    def post(jump) -> None:
        callback(int(jump.delta.nanoseconds), now_ns(node))

    return node.get_clock().create_jump_callback(threshold, post_callback=post)


def object_info(node: Any, data: str, parse: Callable[[dict], Any]) -> tuple[dict, Any] | None:
    """The object info message's document and `parse(doc)` (the node's own fields of it), or
    None after counting a "bad_object_info" drop (node.drops) when either fails."""
    import json

    from grasp_msgs_py import services

    try:
        doc = json.loads(data)
        return doc, parse(doc)
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        node.drops.drop(
            "bad_object_info",
            f"dropped object info on {services.OBJECT_INFO}: {type(e).__name__}: {e}",
        )
        return None


def future_episode(node: Any, info: dict, reset_ns: int) -> bool:
    """The time rule for an episode start: object info whose reset stamp is ahead of the
    clock by more than the node's tolerance (node.tol_ns) would discard every frame until the
    clock got there, so it is refused (a "future_episode_info" drop) and the episode stays."""
    now = now_ns(node)
    if not time_rule.ahead_of(reset_ns, now, node.tol_ns):
        return False
    node.drops.drop(
        "future_episode_info",
        f"dropped object info of episode {info.get('episode')}: its reset stamp "
        f"{reset_ns / 1e9:.3f} s is ahead of the clock ({now / 1e9:.3f} s)",
    )
    return True


def warn_undeclared(node: Any) -> list[str]:
    """Warn about every parameter given to the node (parameter file, -p) that it does not
    declare, e.g. `-p model:=...` for model_dir (rclpy ignores those silently); returns them."""
    declared = set(node._parameters)
    unknown = sorted(n for n in node._parameter_overrides if n not in declared)
    for name in unknown:
        close = difflib.get_close_matches(name, sorted(declared), n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]}?)" if close else ""
        node.get_logger().warning(
            f"parameter {name!r} is not a parameter of {node.get_name()} and is ignored{hint}; "
            f"its parameters: {', '.join(sorted(declared))}"
        )
    return unknown


def help_requested(argv: list[str] | None, doc: str, params_file: str) -> bool:
    """True (after printing `doc` and where the parameters are described) when the command
    line asks for --help/-h before any --ros-args: the node is then not started."""
    args = list(sys.argv[1:] if argv is None else argv[1:])
    if "--ros-args" in args:
        args = args[: args.index("--ros-args")]
    if not ({"-h", "--help"} & set(args)):
        return False
    print(doc.strip())
    print(
        f"\nParameters (with descriptions and defaults): {params_file}\n"
        "Usage: <node> [--ros-args --params-file FILE -p NAME:=VALUE -r __ns:=/robot1 ...]"
    )
    return True


def descriptor(
    description: str, lo: float | None = None, hi: float | None = None, read_only: bool = True
) -> Any:
    """A parameter's descriptor: its description (`ros2 param describe`), whether it may change
    at run time, and its floating-point range [lo, hi] when lo is given."""
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def frame_trace(node: Any) -> Any:
    """Declare the node's `trace_dir` parameter and return its `frame_trace.Trace` (off when
    the parameter is empty, the default)."""
    from grasp_msgs_py.frame_trace import Trace

    node.declare_parameter(
        "trace_dir",
        "",
        descriptor(
            "directory for a per-frame event trace (<node>-<pid>.csv, monotonic ns) that "
            "grasp_msgs_py.frame_trace.hops joins into per-hop latencies; empty: off"
        ),
    )
    return Trace(str(node.get_parameter("trace_dir").value), node.get_name())


class GcWatch:
    """Python's cyclic garbage collector, timed: a full collection of a node's heap (rclpy,
    MuJoCo, torch: about 200,000 tracked objects) stops every thread for 90-280 ms, longer than
    a watchdog period. `run` freezes what exists once the node is up (`gc.freeze`: those
    objects are never scanned again, refcounting still frees them), so a collection scans only
    what came later; the pauses are reported on ~/stats, the recent long ones (over `slow_ms`)
    with their start on the system-wide monotonic clock, so that a stall seen elsewhere can be
    laid beside them."""

    def __init__(self, slow_ms: float = 20.0, keep: int = 20) -> None:
        self.collections, self.max_ms, self.total_ms = 0, 0.0, 0.0
        self.slow_ms = slow_ms
        self.recent: deque[dict] = deque(maxlen=keep)
        self._t: float | None = None
        self._wall = 0.0

    def start(self) -> None:
        if self._on_gc not in gc.callbacks:
            gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t, self._wall = time.perf_counter(), time.monotonic()
        elif self._t is not None:
            ms = (time.perf_counter() - self._t) * 1e3
            self.collections += 1
            self.total_ms += ms
            self.max_ms = max(self.max_ms, ms)
            if ms > self.slow_ms:
                gen = info.get("generation")
                self.recent.append({"wall": round(self._wall, 4), "ms": round(ms, 1), "gen": gen})
            self._t = None

    def as_dict(self) -> dict:
        return {
            "gc_collections": self.collections,
            "gc_max_ms": round(self.max_ms, 2),
            "gc_total_ms": round(self.total_ms, 1),
            "gc_frozen": gc.get_freeze_count(),
            "gc_slow_recent": list(self.recent),
        }


GC = GcWatch()


def freeze_heap() -> None:
    """Collect once, then move every object alive to the collector's permanent generation;
    from now on the collector's pauses are timed (`GC`)."""
    gc.collect()
    gc.freeze()
    GC.start()


class Stats:
    """A node's ~/stats (std_msgs/String JSON of its counters) and its /diagnostics status, every
    `period_s` of wall time (a steady clock: they report while sim time stands still), and one
    warning each time more inputs were dropped. `report()` returns the stats document, whether
    the node is degraded (waiting, holding, stale) and the diagnostic values."""

    def __init__(
        self,
        node: Any,
        drops: Any,
        period_s: float,
        report: Callable[[], tuple[dict, bool, Mapping[str, Any]]],
    ) -> None:
        from rclpy.clock import Clock, ClockType
        from std_msgs.msg import String

        from grasp_msgs_py import qos, services

        self.node, self.drops, self.report = node, drops, report
        self.pub = node.create_publisher(String, services.STATS, qos.STATE_QOS)
        self.diagnostics = Diagnostics(node)
        self._logged_drops = 0
        node.create_timer(period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        from std_msgs.msg import String

        from grasp_msgs_py import services

        doc, degraded, values = self.report()
        doc = {**doc, **GC.as_dict(), "pid": os.getpid()}  # a restarted node: a new pid
        self.pub.publish(String(data=services.to_json(doc)))
        total = self.drops.total()
        self.diagnostics.publish(doc["state"], degraded, values, total)
        if total > self._logged_drops:
            self.node.get_logger().warning(f"dropped inputs so far: {dict(self.drops.counts)}")
            self._logged_drops = total


def run(
    make: Callable[[], Any],
    name: str,
    argv: list[str] | None,
    doc: str,
    params_file: str,
    executor: Callable[[], Any] | None = None,
    clean_errors: tuple[type[BaseException], ...] = (),
) -> int:
    """A node's `main`: --help prints `doc` and starts nothing; otherwise make the node and spin
    it (on the executor `executor()` makes after rclpy's init; default rclpy's) until Ctrl-C or
    SIGTERM (exit 0). A start-up error is one fatal line and exit 1 (`clean_errors`: their
    message alone, no type); so is a node whose `_failed` is set when it stops. The node's
    `close()`, if any, runs before it is destroyed."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from grasp_msgs_py import stopping

    if help_requested(argv, doc, params_file):
        return 0
    stopping.init(argv)
    node = None
    rc = 0
    try:
        node = make()
        freeze_heap()  # the node is up: what exists now lives as long as it does
        rclpy.spin(node, executor=None if executor is None else executor())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except clean_errors as e:
        rclpy.logging.get_logger(name).fatal(str(e))
        rc = 1
    except Exception as e:  # noqa: BLE001 - start-up errors: one clear line, exit 1
        if not stopping.requested():  # else Ctrl-C surfacing from rclpy's C++ code: a stop
            rclpy.logging.get_logger(name).fatal(f"{type(e).__name__}: {e}")
            rc = 1
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            if getattr(node, "_failed", None) is not None:
                rc = 1
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


class Diagnostics:
    """One diagnostic_msgs/DiagnosticStatus per node on /diagnostics, named after the node's
    fully qualified name, with its state as the message and its counters as values."""

    def __init__(self, node: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from grasp_msgs_py import qos

        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, qos.STATE_QOS)
        self._drops = 0

    def publish(self, state: str, degraded: bool, values: Mapping[str, Any], drops: int) -> None:
        """WARN while `degraded` (waiting, holding, stale) or when inputs were dropped since the
        last report, else OK."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        new_drops = drops - self._drops
        self._drops = drops
        level = DiagnosticStatus.WARN if degraded or new_drops > 0 else DiagnosticStatus.OK
        message = state + (
            f"; {new_drops} input(s) dropped since the last report" if new_drops else ""
        )
        status = DiagnosticStatus(
            level=level,
            name=self.node.get_fully_qualified_name(),
            message=message,
            hardware_id=HARDWARE_ID,
            values=[KeyValue(key=str(k), value=str(v)) for k, v in _flat(values).items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)


def _flat(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in values.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
