"""Per-frame event times of the lockstep pipeline, for finding which hop a slow period waits on.

With the nodes' `trace_dir` parameter set, each node process appends one CSV line per event
to `<trace_dir>/<node>-<pid>.csv`: the event, the frame's stamp (ns of simulated time, the same
stamp on the clouds, the observation and the command that answers them) and the system-wide
monotonic clock (ns), so the three processes' lines can be placed on one time axis. `hops`
joins them per frame into the hops of `HOPS`, from the simulator casting the frame's clouds to
its loop waking up on the answering command. A transport hop includes the receiving executor's
delay in taking the message: that is where an answer waits unseen.

ROS-free (the nodes call `Trace.mark`); off (no file, no work) when the directory is empty.
"""

from __future__ import annotations

import atexit
import csv
import os
import threading
import time
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np

# events, in pipeline order (the node that marks each, what happened)
FRAME = "frame"  # sim: the frame's clouds are cast, about to be published
REPUBLISH = "republish"  # sim: the frame re-published, unanswered after lockstep_wait_s
CLOUD_IN = ("cloud0_in", "cloud1_in")  # perception: a camera's cloud taken by the executor
JS_IN = "js_in"  # perception: a joint state taken (one per tick; the frame's own is published
# before its clouds are cast, so the joint_state hop is usually negative)
OBS_OUT = "obs_out"  # perception: the observation published
OBS_REPEAT = "obs_repeat"  # perception: a re-published frame answered again
OBS_IN = "obs_in"  # policy: the observation taken
CMD_OUT = "cmd_out"  # policy: the command published
CMD_REPEAT = "cmd_repeat"  # policy: a repeated observation answered again
CMD_IN = "cmd_in"  # sim: the command taken (before the simulator's lock)
WAKE = "wake"  # sim: the loop woke up for the next period on the answered frame

# hops: name -> (from event, to event); a frame's first occurrence of each event
HOPS = {
    "sim_to_perception": (FRAME, "cloud_in"),  # cloud_in: the later of the two cameras
    "joint_state": (FRAME, JS_IN),  # the frame's joint state, beside the clouds
    "perception": ("pair_in", OBS_OUT),  # pair_in: the later of cloud_in and js_in
    "perception_to_policy": (OBS_OUT, OBS_IN),
    "policy": (OBS_IN, CMD_OUT),
    "policy_to_sim": (CMD_OUT, CMD_IN),
    "sim_wake": (CMD_IN, WAKE),
}
FLUSH_S = 1.0


class Trace:
    """One node process's event log. `mark` is thread-safe and cheap (a tuple appended);
    lines reach the file at most FLUSH_S after they were marked, and at exit."""

    def __init__(self, trace_dir: str, node: str) -> None:
        self.path: Path | None = None
        self._lines: list[tuple[str, int, int]] = []
        self._lock = threading.Lock()
        self._flushed = time.monotonic()
        if not trace_dir:
            return
        d = Path(trace_dir)
        d.mkdir(parents=True, exist_ok=True)
        self.path = d / f"{node}-{os.getpid()}.csv"
        self.path.write_text("event,stamp_ns,mono_ns\n")
        atexit.register(self.flush)

    @property
    def on(self) -> bool:
        return self.path is not None

    def mark(self, event: str, stamp_ns: int) -> None:
        if self.path is None:
            return
        now = time.monotonic_ns()
        with self._lock:
            self._lines.append((event, int(stamp_ns), now))
        if now * 1e-9 - self._flushed > FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self.path is None:
            return
        with self._lock:
            lines, self._lines = self._lines, []
            self._flushed = time.monotonic()
        if lines:
            with self.path.open("a") as f:
                f.writelines(f"{e},{s},{t}\n" for e, s, t in lines)


def read(path: Path) -> list[tuple[str, int, int]]:
    """A trace file's events (a line cut short by a killed process is skipped)."""
    out = []
    with Path(path).open() as f:
        for row in csv.DictReader(f):
            try:
                out.append((row["event"], int(row["stamp_ns"]), int(row["mono_ns"])))
            except (KeyError, TypeError, ValueError):
                continue
    return out


def _first(events: Iterable[tuple[str, int, int]], window: tuple[int, int] | None = None):
    """{(event, stamp): first mono_ns}, only events inside the monotonic window if given."""
    first: dict[tuple[str, int], int] = {}
    for e, s, t in events:
        if window is None or window[0] <= t <= window[1]:
            first.setdefault((e, s), t)
    for (e, s), t in list(first.items()):  # each camera's first cloud; the later one pairs
        if e == CLOUD_IN[0] and (CLOUD_IN[1], s) in first:
            first[("cloud_in", s)] = max(t, first[(CLOUD_IN[1], s)])
    for (e, s), t in list(first.items()):  # the pair is complete with the frame's joint state
        if e == "cloud_in" and (JS_IN, s) in first:
            first[("pair_in", s)] = max(t, first[(JS_IN, s)])
    return first


def hops(trace_dir: Path, slow_s: float, keep: int = 30) -> dict:
    """Per hop: frames timed, p50 / p99 / max ms; the frames whose whole round (frame to wake)
    took over `slow_s`, each with its hop times and the hop that took longest; and frames lost
    on the way (a stage's output with no input at the next stage). A simulator restart starts
    a new timeline whose stamps repeat the old one's: each simulator process's file is joined
    only with the others' events inside its own lifetime."""
    files = sorted(Path(trace_dir).glob("*.csv"))
    by_node: dict[str, list] = {"sim_node": [], "perception_node": [], "policy_node": []}
    sims = []
    for f in files:
        node = f.stem.rsplit("-", 1)[0]
        ev = read(f)
        if node == "sim_node":
            if ev:
                sims.append(ev)
        elif node in by_node:
            by_node[node].extend(ev)
    per_hop: dict[str, list[float]] = {h: [] for h in HOPS}
    slow: list[dict] = []
    lost = {"cloud_pair": 0, "observation": 0, "command": 0}
    frames = republished = 0
    for sim in sims:
        window = (min(t for _, _, t in sim), max(t for _, _, t in sim))
        first = _first(sim)
        for node in ("perception_node", "policy_node"):
            first.update(_first(by_node[node], window))
        stamps = sorted({s for e, s in first if e == FRAME})
        for s in stamps:
            frames += 1
            republished += (REPUBLISH, s) in first
            times = {}
            for h, (a, b) in HOPS.items():
                if (a, s) in first and (b, s) in first:
                    times[h] = (first[(b, s)] - first[(a, s)]) * 1e-6
                    per_hop[h].append(times[h])
            if (WAKE, s) in first:
                total = (first[(WAKE, s)] - first[(FRAME, s)]) * 1e-9
                if total > slow_s:
                    worst = max(times, key=times.get) if times else None
                    slow.append(
                        {
                            "stamp_s": round(s * 1e-9, 3),
                            "round_ms": round(total * 1e3, 1),
                            "worst": worst,
                            **{h: round(v, 1) for h, v in times.items()},
                        }
                    )
            lost["cloud_pair"] += (FRAME, s) in first and ("cloud_in", s) not in first
            lost["observation"] += (OBS_OUT, s) in first and (OBS_IN, s) not in first
            lost["command"] += (CMD_OUT, s) in first and (CMD_IN, s) not in first
    summary = {}
    for h, v in per_hop.items():
        a = np.asarray(v)
        summary[h] = (
            {"n": 0}
            if not len(a)
            else {
                "n": len(a),
                "p50_ms": round(float(np.median(a)), 2),
                "p99_ms": round(float(np.percentile(a, 99)), 2),
                "max_ms": round(float(a.max()), 2),  # as the percentiles: p99 <= max
                "over_slow": int((a > slow_s * 1e3).sum()),
            }
        )
    return {
        "files": len(files),
        "frames": frames,
        "republished": republished,
        "hops": summary,
        "slow_frames": len(slow),
        "slow_by_worst_hop": dict(Counter(r["worst"] for r in slow)),
        "slow_recent": slow[-keep:],
        "lost": lost,
    }


def main(argv: list[str] | None = None) -> int:
    """`python -m grasp_msgs_py.frame_trace <trace_dir> [--slow-s S]`: the hops as JSON."""
    import argparse
    import json

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("trace_dir", type=Path, help="the nodes' trace_dir")
    ap.add_argument("--slow-s", type=float, default=0.2, help="a slow frame's round (wall s)")
    args = ap.parse_args(argv)
    if not args.trace_dir.is_dir():
        ap.error(f"{args.trace_dir}: no such directory")
    print(json.dumps(hops(args.trace_dir, args.slow_s), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
