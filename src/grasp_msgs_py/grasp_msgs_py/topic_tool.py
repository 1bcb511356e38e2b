"""grasp_topic: a small stand-in for `ros2 topic` (ros2cli is not installed): list, echo, hz.

    grasp_topic list [-t]
    grasp_topic echo /grasp/command [--once | --count N] [--field header.stamp] [--full]
    grasp_topic hz /grasp/camera_1/points [--window N] [--duration S]

The message type is discovered from the graph and imported from its 'pkg/msg/Name' string.
Subscriptions take the strongest QoS every publisher offers (`qos.compatible_qos`): best
effort for sensor-data topics, transient local for latched ones. Exit codes: 0 done, 1 no
message within --timeout, 2 bad usage (bad topic name, unknown topic or type).
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.validate_full_topic_name import validate_full_topic_name

from grasp_msgs_py import contract, qos

MAX_INLINE = 16  # longer arrays are summarised as length/min/max
CLOUD_POINTS_SHOWN = 5


class UsageError(Exception):
    """A user mistake: reported on stderr, exit code 2."""


# --- type and topic resolution ---------------------------------------------------------------
def import_message_type(type_name: str) -> type:
    """The message class of 'pkg/msg/Name' (also 'pkg/Name'), without rosidl_runtime_py."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise UsageError(f"bad message type {type_name!r}, expected 'pkg/msg/Name'")
    pkg, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as e:
        raise UsageError(f"cannot import message type {type_name!r}: {e}") from e


def full_topic_name(topic: str) -> str:
    """Absolute topic name ('chatter' -> '/chatter'); UsageError when it is invalid."""
    name = topic if topic.startswith("/") else "/" + topic
    try:
        validate_full_topic_name(name)
    except InvalidTopicNameException as e:
        raise UsageError(f"invalid topic name {topic!r}: {e}") from e
    return name


def wait_for_topic(node: Node, executor: SingleThreadedExecutor, topic: str, wait: float) -> str:
    """The type of `topic` once discovery has seen a publisher of it (at most `wait` s)."""
    deadline = time.monotonic() + wait
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types and node.get_publishers_info_by_topic(topic):
            if len(types) > 1:
                raise UsageError(f"topic {topic} has several types: {types}")
            return types[0]
        if time.monotonic() >= deadline:
            raise UsageError(f"unknown topic {topic}: no publisher seen within {wait:g} s")
        executor.spin_once(timeout_sec=0.05)


# --- printing --------------------------------------------------------------------------------
def _is_msg(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, np.integer | np.bool_):
        return str(value.item())
    return str(value)


def _summary(values: Sequence[Any]) -> str:
    """An array too long to print: its length and, for numbers, min/max, else the first few."""
    arr = np.asarray(values)
    if arr.dtype.kind in "biuf" and arr.size:
        return f"<{arr.size} values, min {_scalar(arr.min())}, max {_scalar(arr.max())}>"
    head = ", ".join(_scalar(v) for v in values[:3])
    return f"<{len(values)} elements: {head}, ...>"


def format_value(value: Any, indent: int = 0, limit: int = MAX_INLINE) -> list[str]:
    """YAML-ish lines for a message, sequence or scalar (fields via get_fields_and_field_types);
    sequences longer than `limit` are summarised."""
    pad = "  " * indent
    if _is_msg(value):
        lines = []
        for field in value.get_fields_and_field_types():
            sub = getattr(value, field)
            if _is_msg(sub) or (_is_seq(sub) and len(sub) and _is_msg(sub[0])):
                lines.append(f"{pad}{field}:")
                lines.extend(format_value(sub, indent + 1, limit))
            else:
                lines.append(f"{pad}{field}: {_inline(sub, limit)}")
        return lines or [f"{pad}{{}}"]
    if _is_seq(value) and len(value) and _is_msg(value[0]):
        lines = []
        for item in value[:limit]:
            sub = format_value(item, indent + 1, limit)
            lines.append(f"{pad}- {sub[0].lstrip()}")
            lines.extend(sub[1:])
        if len(value) > limit:
            lines.append(f"{pad}- ... ({len(value) - limit} more)")
        return lines
    return [f"{pad}{_inline(value, limit)}"]


def _is_seq(value: Any) -> bool:
    return not isinstance(value, str | bytes) and hasattr(value, "__len__")


def _inline(value: Any, limit: int = MAX_INLINE) -> str:
    if isinstance(value, bytes | bytearray):
        return f"<{len(value)} bytes>" if len(value) > limit else str(list(value))
    if _is_seq(value):
        if len(value) > limit:
            return _summary(value)
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    return _scalar(value)


def format_cloud(msg: Any) -> list[str]:
    """PointCloud2: its header, shape and fields, and the first points decoded, not the bytes."""
    from grasp_msgs_py.convert import msg_to_cloud

    lines = ["header:", *format_value(msg.header, 1)]
    lines += [f"height: {msg.height}", f"width: {msg.width}", "fields:"]
    lines += [
        f"  - {{name: {f.name}, offset: {f.offset}, datatype: {f.datatype}, count: {f.count}}}"
        for f in msg.fields
    ]
    lines += [
        f"is_bigendian: {msg.is_bigendian}",
        f"point_step: {msg.point_step}",
        f"row_step: {msg.row_step}",
        f"data: <{len(msg.data)} bytes>",
        f"is_dense: {msg.is_dense}",
    ]
    try:
        xyz, rgb = msg_to_cloud(msg, skip_nans=False)
    except ValueError as e:
        return lines + [f"points: <not decoded: {e}>"]
    lines.append(f"points:  # first {min(CLOUD_POINTS_SHOWN, len(xyz))} of {len(xyz)}")
    for i in range(min(CLOUD_POINTS_SHOWN, len(xyz))):
        x, y, z = xyz[i]
        color = "" if rgb is None else f", rgb: {rgb[i].tolist()}"
        lines.append(f"  - {{x: {x:.6g}, y: {y:.6g}, z: {z:.6g}{color}}}")
    return lines


def select_field(msg: Any, path: str) -> Any:
    """msg.a.b.2.c for path 'a.b.2.c' (integer parts index sequences)."""
    value = msg
    for part in path.split("."):
        if part.lstrip("-").isdigit() and _is_seq(value):
            try:
                value = value[int(part)]
            except IndexError as e:
                raise UsageError(f"index {part} out of range in field {path!r}") from e
        elif _is_msg(value) and part in value.get_fields_and_field_types():
            value = getattr(value, part)
        else:
            raise UsageError(f"message has no field {path!r} (at {part!r})")
    return value


def format_message(msg: Any, field: str | None = None, limit: int = MAX_INLINE) -> str:
    """The echo text of one message (or of one of its fields)."""
    if field:
        value = select_field(msg, field)
        lines = format_value(value, 0, limit) if _is_msg(value) else [_inline(value, limit)]
    elif type(msg).__name__ == "PointCloud2" and hasattr(msg, "fields") and limit == MAX_INLINE:
        lines = format_cloud(msg)
    else:
        lines = format_value(msg, 0, limit)
    return "\n".join(lines)


# --- commands --------------------------------------------------------------------------------
LIST_SETTLE_S = 1.0  # list: the topic set must stay unchanged this long (discovery is gradual)


def list_settled(topics: set[str], own: set[str], unchanged_s: float) -> bool:
    """Discovery has settled for `list`: the topic set has not changed for LIST_SETTLE_S and
    holds a topic this tool does not publish itself. A known node is not enough: on a loaded
    machine its endpoints arrive after it, and `list` would print only its own topics."""
    return unchanged_s >= LIST_SETTLE_S and bool(topics - own)


def cmd_list(node: Node, executor: SingleThreadedExecutor, args: argparse.Namespace) -> int:
    start = time.monotonic()
    deadline = start + args.wait
    own = {
        n
        for n, _ in node.get_publisher_names_and_types_by_node(
            node.get_name(), node.get_namespace()
        )
    }
    seen: set[str] = set()
    changed = start
    while time.monotonic() < deadline:  # discovery needs a moment; listen until it settles
        executor.spin_once(timeout_sec=0.05)
        now = set(n for n, _ in node.get_topic_names_and_types())
        if now != seen:
            seen, changed = now, time.monotonic()
        elif list_settled(now, own, time.monotonic() - changed):
            break
    for name, types in sorted(node.get_topic_names_and_types()):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _subscribe(
    node: Node, executor: SingleThreadedExecutor, args: argparse.Namespace, callback, raw: bool
) -> str:
    topic = full_topic_name(args.topic)
    type_name = wait_for_topic(node, executor, topic, args.wait)
    msg_type = import_message_type(type_name)
    offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]
    node.create_subscription(msg_type, topic, callback, qos.compatible_qos(offered), raw=raw)
    return type_name


def _spin_until(executor: SingleThreadedExecutor, done, timeout: float | None) -> bool:
    """Spin until done() (True) or timeout (False)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while not done():
        if deadline is not None and time.monotonic() >= deadline:
            return False
        executor.spin_once(timeout_sec=0.1)
    return True


def cmd_echo(node: Node, executor: SingleThreadedExecutor, args: argparse.Namespace) -> int:
    count = 1 if args.once else args.count
    seen = 0

    def on_msg(msg: Any) -> None:
        nonlocal seen
        if count and seen >= count:
            return
        seen += 1
        limit = sys.maxsize if args.full else MAX_INLINE
        print(format_message(msg, args.field, limit), "---", sep="\n", flush=True)

    _subscribe(node, executor, args, on_msg, raw=False)
    ok = _spin_until(executor, lambda: bool(count) and seen >= count, args.timeout)
    if not ok and seen == 0:
        print(f"no message on {args.topic} within {args.timeout:g} s", file=sys.stderr)
        return 1
    return 0


def hz_stats(arrivals: Sequence[float]) -> tuple[float, float, float, float]:
    """(rate Hz, min, max, std of the periods in s) of monotonic arrival times."""
    periods = np.diff(np.asarray(arrivals, dtype=np.float64))
    mean = periods.mean()
    return 1.0 / mean, periods.min(), periods.max(), periods.std()


def cmd_hz(node: Node, executor: SingleThreadedExecutor, args: argparse.Namespace) -> int:
    from rosgraph_msgs.msg import Clock

    arrivals: deque[float] = deque(maxlen=args.window + 1)
    sim: deque[float] = deque(maxlen=args.window + 1)  # /clock at each arrival, if any
    clock: list[float] = []

    def on_clock(msg: Any) -> None:
        clock[:] = [msg.clock.sec + msg.clock.nanosec * 1e-9]

    node.create_subscription(Clock, contract.CLOCK, on_clock, qos.CLOCK_QOS)

    def on_msg(_raw: Any) -> None:
        arrivals.append(time.monotonic())
        sim.append(clock[0] if clock else math.nan)

    _subscribe(node, executor, args, on_msg, raw=True)

    def report() -> bool:
        if len(arrivals) < 2:
            print("no new messages" if not arrivals else "waiting for a second message")
            return False
        rate, lo, hi, std = hz_stats(arrivals)
        print(
            f"average rate: {rate:.3f} (per wall-clock second)\n\tmin: {lo:.3f}s max: {hi:.3f}s "
            f"std dev: {std:.5f}s window: {len(arrivals) - 1}",
            flush=True,
        )
        span = sim[-1] - sim[0]
        if math.isfinite(span) and span > 0:  # a simulator's /clock runs: lockstep may be fast
            print(
                f"\tper simulated second: {(len(sim) - 1) / span:.3f} (/clock ran "
                f"{span / (arrivals[-1] - arrivals[0]):.2f}x real time)",
                flush=True,
            )
        return True

    start = time.monotonic()
    next_report = start + 1.0
    while args.duration is None or time.monotonic() - start < args.duration:
        executor.spin_once(timeout_sec=0.05)
        if args.duration is None and time.monotonic() >= next_report:
            report()
            next_report += 1.0
    return 0 if report() else 1


# --- entry point -----------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="grasp_topic", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    ls = sub.add_parser("list", help="topic names (and types)")
    ls.add_argument("-t", "--show-types", action="store_true", help="also print the types")
    ls.add_argument(
        "--wait",
        type=float,
        default=5.0,
        help="longest discovery time (s, default 5); it ends earlier once the topic set has "
        f"not changed for {LIST_SETTLE_S:g} s",
    )

    def topic_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("topic")
        sp.add_argument(
            "--wait", type=float, default=5.0, help="how long to wait for a publisher (s)"
        )

    echo = sub.add_parser("echo", help="print messages")
    topic_args(echo)
    echo.add_argument("--once", action="store_true", help="print one message and exit")
    echo.add_argument("--count", type=int, default=0, help="exit after N messages")
    echo.add_argument("--field", help="print only this field, e.g. header.stamp or position.0")
    echo.add_argument("--timeout", type=float, default=None, help="give up after S seconds")
    echo.add_argument("--full", action="store_true", help="print arrays in full (and raw clouds)")

    hz = sub.add_parser("hz", help="message rate")
    topic_args(hz)
    hz.add_argument("--window", type=int, default=10000, help="periods averaged (default 10000)")
    hz.add_argument("--duration", type=float, default=None, help="measure S seconds, then exit")
    return p


COMMANDS = {"list": cmd_list, "echo": cmd_echo, "hz": cmd_hz}


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if getattr(args, "window", 1) < 1 or getattr(args, "count", 0) < 0:
        print("grasp_topic: --window must be >= 1 and --count >= 0", file=sys.stderr)
        return 2
    if getattr(args, "topic", None) is not None:
        try:  # validate before paying for rclpy.init
            args.topic = full_topic_name(args.topic)
        except UsageError as e:
            print(f"grasp_topic: {e}", file=sys.stderr)
            return 2
    context = rclpy.Context()
    rclpy.init(args=None, context=context)
    node = rclpy.create_node(
        f"grasp_topic_{time.time_ns() % 1_000_000_000}",
        context=context,
        start_parameter_services=False,
        enable_rosout=False,
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        return COMMANDS[args.command](node, executor, args)
    except UsageError as e:
        print(f"grasp_topic: {e}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
