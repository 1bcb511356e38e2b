"""Soak of the three-node stack (issue 17): resets, lifts, pushes, node restarts and injected bad
messages, cycling through more distinct objects than the simulator's cache bound, with each
node's RSS sampled. A benchmark, not a test (the issue asks for >= 30 minutes):

    python benchmarks/soak_stack.py --minutes 30 --out runs/soak/soak.json
    python benchmarks/soak_stack.py --minutes 2        # a short run that shows it works

One cycle: reset (the next object), run 1.5 s of sim time, push, run to 2.5 s, lift (or shake)
test; every cycle a burst of bad input (a cloud pair and an observation stamped 1e6 s ahead, a
foreign observation layout, an object info with a future episode start, values beyond float32,
a stale and a future command); every --restart-every cycles the next node in turn (perception,
policy, sim) is stopped and started again mid-episode (before the lift). Reported, printed and
in --out (JSON):

- stalls: the longest wall-clock gap between two /grasp/contact_state messages (one per
  control period) outside resets, lift tests and restarts, and the number of such gaps longer
  than the watchdog period (time_rule.WATCHDOG_S), each with how far sim time moved across it,
  when the command answering the frame before it came, and the soak's last action before it;
- slow periods: the same bound measured by the simulator itself (~/stats `slow_recent`, each
  lockstep period's own work and its wait for the answering command, on the system-wide
  monotonic clock), outside the same windows: an observer's own pause is not the stack's;
- with --trace-dir, the hops: each frame's way through the pipeline from the nodes' event
  traces (`grasp_msgs_py.frame_trace.hops`), per hop p50 / p99 / max, the slow frames each
  with the hop that took longest, and frames that an output left and the next node never took;
- recoveries: per restart, the wall time from the restart to the first control period the
  restarted node takes part in (lockstep: a period runs only when its cloud is answered), and
  the periods of simulated time from there until three consecutive periods ran (the bound is
  50 control periods);
- RSS: per node process, sampled every --rss-every s from /proc; growth = last sample against
  the first after --warmup-s of that process's life, for processes that lived at least
  --min-life-s (a restarted node starts a new series);
- drops and counters: each node's last ~/stats.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np

from grasp_msgs_py import frame_trace, time_rule

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "src" / "grasp_bringup" / "config" / "stack.yaml"
OBJECTS = (  # more than the default sim_cache_size (4)
    "cube",
    "005_tomato_soup_can",
    "013_apple",
    "006_mustard_bottle",
    "017_orange",
    "cube@1.2",
    "010_potted_meat_can",
)
NODES = ("perception_node", "policy_node", "sim_node")  # restart order
STALL_S = time_rule.WATCHDOG_S  # the bound: no stall longer than the watchdog period
PERIOD_NS = int(round(time_rule.CONTROL_PERIOD_S * 1e9))


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class Watch:
    """/grasp/contact_state and /grasp/command arrivals (wall time), with quiet windows."""

    def __init__(self, client) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from grasp_msgs_py import contract, qos, services
        from grasp_msgs_py import convert as cv

        self.cv = cv
        self.lock = threading.Lock()
        self.contacts: list[tuple[float, int]] = []  # (wall, stamp ns)
        self.commands: dict[int, float] = {}
        self.quiet: list[list[float]] = []  # [start, end] wall windows excluded from stalls
        self.events: list[tuple[float, str]] = []  # (wall, what the soak did): gaps' context
        self.slow: dict[tuple, dict] = {}  # the simulator's own slow periods, by (wall, sim_s)
        self.sim_totals: dict[int, dict] = {}  # per simulator process: its last timing counters
        n = client.node
        n.create_subscription(String, services.CONTACT_STATE, self._on_contact, qos.WATCH_QOS)
        self.gc: dict[tuple, dict] = {}  # every node's long collector pauses, by (node, wall)
        for exe in NODES:
            n.create_subscription(
                String, f"/{exe}/stats", lambda m, e=exe: self._on_stats(e, m), qos.STATE_QOS
            )
        n.create_subscription(JointState, contract.COMMAND, self._on_cmd, qos.WATCH_QOS)

    def _on_contact(self, msg) -> None:
        stamp = int(round(json.loads(msg.data)["stamp"] * 1e9))
        with self.lock:
            self.contacts.append((time.monotonic(), stamp))
            if len(self.contacts) > 200_000:
                del self.contacts[:100_000]

    def _on_stats(self, node: str, msg) -> None:
        doc = json.loads(msg.data)
        with self.lock:
            for p in doc.get("gc_slow_recent", []):
                self.gc.setdefault((node, p["wall"]), {"node": node, **p})
            if node != "sim_node":
                return
            for p in doc.get("slow_recent", []):
                self.slow.setdefault((p["wall"], p["sim_s"]), p)
            keys = ("periods_timed", "slow_periods", "slow_periods_waiting")
            self.sim_totals[doc.get("pid", 0)] = {k: doc.get(k) for k in keys} | {
                k: v for k, v in doc.items() if k.endswith("_wall_max_ms")
            }

    def slow_periods(self, t0: float, keep: int = 50) -> dict:
        """The simulator's own periods over the watchdog period, outside the quiet windows
        (the first `keep` with the soak's last action before them)."""
        with self.lock:
            slow = sorted(self.slow.values(), key=lambda p: p["wall"])
            quiet = [tuple(q) for q in self.quiet]
            totals = list(self.sim_totals.values())
            pauses = sorted(self.gc.values(), key=lambda p: p["wall"])

        def end(p: dict) -> float:
            return p["wall"] + (p["work_ms"] + p["wait_ms"]) / 1e3

        out = [p for p in slow if not any(p["wall"] <= q1 and end(p) >= q0 for q0, q1 in quiet)]

        def during(p: dict) -> list[str]:  # the collector pauses inside the period
            return [
                f"{g['node']} {g['ms']:g} ms (gen {g['gen']})"
                for g in pauses
                if p["wall"] <= g["wall"] + g["ms"] / 1e3 and g["wall"] <= end(p)
            ]

        listed = []
        for p in out[:keep]:
            last, ago = self._before(p["wall"])
            listed.append(
                {**p, "at_s": p["wall"] - t0, "after": last, "after_s": ago, "gc": during(p)}
            )
        return {
            "slow_periods": len(out),
            "slow_waiting": sum(p["wait_ms"] > p["work_ms"] for p in out),
            "max_period_s": max((p["wait_ms"] + p["work_ms"] for p in out), default=0.0) / 1e3,
            "in_quiet_windows": len(slow) - len(out),
            "with_gc_pause": sum(bool(during(p)) for p in out),
            "gc_pauses_over_20ms": len(pauses),
            "per_simulator": totals,
            "listed": listed,
        }

    def _on_cmd(self, msg) -> None:
        from grasp_msgs_py import contract

        if msg.header.frame_id == contract.HOLD_FRAME:
            return
        with self.lock:
            self.commands.setdefault(self.cv.stamp_to_ns(msg.header.stamp), time.monotonic())
            if len(self.commands) > 200_000:
                for k in sorted(self.commands)[:100_000]:
                    del self.commands[k]

    def mark(self, what: str) -> None:
        with self.lock:
            self.events.append((time.monotonic(), what))

    def _before(self, t: float) -> tuple[str | None, float | None]:
        """The soak's last action before wall time t, and how long before."""
        i = bisect.bisect_right([w for w, _ in self.events], t) - 1
        return (None, None) if i < 0 else (self.events[i][1], t - self.events[i][0])

    def begin_quiet(self) -> None:
        with self.lock:
            self.quiet.append([time.monotonic(), math.inf])

    def end_quiet(self) -> None:
        with self.lock:
            self.quiet[-1][1] = time.monotonic() + 0.5

    def stalls(self, t0: float | None = None, keep: int = 50) -> dict:
        """The gaps between contact states outside the quiet windows; each one over the
        watchdog period (the first `keep`) with what tells its cause apart: how far sim time
        moved across it (0: the simulator re-published an unanswered frame), how long the
        command answering the frame before it took to come (None: it never came, a lost
        frame or a lost command), and the soak's last action before it and how long before."""
        with self.lock:
            walls = np.array([w for w, _ in self.contacts])
            stamps = np.array([s for _, s in self.contacts])
            quiet = [tuple(q) for q in self.quiet]
            commands = dict(self.commands)
        if len(walls) < 2:
            return {"max_gap_s": None, "gaps_over_watchdog": 0}
        a, b = walls[:-1], walls[1:]
        ok = np.ones(len(a), bool)
        for q0, q1 in quiet:
            ok &= (b < q0) | (a > q1)
        gaps = (b - a)[ok]
        over = []
        keys = np.array(sorted(commands), dtype=np.int64)
        for i in np.flatnonzero(ok & (b - a > STALL_S))[:keep]:
            # the contact state's stamp is a float of seconds: the command's exact stamp is
            # the nearest one within a microsecond
            j = int(np.searchsorted(keys, stamps[i]))
            near = [k for k in keys[max(j - 1, 0) : j + 1] if abs(int(k) - int(stamps[i])) < 1000]
            answered = commands.get(int(near[0])) if near else None
            last, ago = self._before(float(a[i]))
            over.append(
                {
                    "at_s": float(a[i] - (t0 if t0 is not None else walls[0])),
                    "gap_s": float(b[i] - a[i]),
                    "sim_advance_s": float((stamps[i + 1] - stamps[i]) / 1e9),
                    "command_after_s": None if answered is None else float(answered - a[i]),
                    "after": last,
                    "after_s": ago,
                }
            )
        return {
            "max_gap_s": float(gaps.max()) if len(gaps) else None,
            "gaps_over_watchdog": int((gaps > STALL_S).sum()),
            "periods_seen": len(walls),
            "over_watchdog": over,
        }

    def steady_after(self, index: int, guard: float) -> tuple[int, int]:
        """(stamp of the first contact state from `index` on, stamp where three consecutive
        periods had run): in lockstep each period end means its cloud was answered."""
        deadline = time.monotonic() + guard
        while time.monotonic() < deadline:
            with self.lock:
                st = [s for _, s in self.contacts[index:]]
            for i in range(len(st) - 3):
                d = np.diff(st[i : i + 4])
                if (np.abs(d - PERIOD_NS) < 1000).all():
                    return st[0], st[i]
            time.sleep(0.02)
        raise RuntimeError(f"the stack did not run steadily again within {guard:g} s wall")


def inject_bad(client, pubs: dict, now_ns: int) -> None:
    """One burst of the hostile inputs of issue 17 (each is dropped and counted by a node)."""
    from std_msgs.msg import String

    from grasp_msgs_py import contract, obs_layout, services
    from grasp_msgs_py import convert as cv

    far = now_ns + 10**15
    rgb = np.full((40, 3), 153, np.uint8)
    xyz = np.c_[np.linspace(0.2, 0.4, 40), np.zeros(40), np.zeros(40)]
    for pub in pubs["clouds"]:
        pub.publish(cv.cloud_to_msg(xyz, rgb, contract.WORLD_FRAME, cv.stamp_from_ns(far)))
        time.sleep(0.01)
    big = xyz.copy()
    big[0, 0] = 1e30
    pubs["clouds"][0].publish(cv.cloud_to_msg(big, rgb, contract.WORLD_FRAME, now_ns / 1e9))
    vec = np.zeros(obs_layout.SIZE)
    pubs["obs"].publish(cv.obs_to_msg(vec, cv.stamp_from_ns(far), obs_layout.VERSION))
    vec[3] = 1e39
    pubs["obs"].publish(cv.obs_to_msg(vec, cv.stamp_from_ns(now_ns), obs_layout.VERSION))
    pubs["layout"].publish(String(data=json.dumps({"version": "grasp-obs-v0", "size": 9})))
    if client.info:
        info = dict(client.info, reset_ns=far, episode=-1)
        pubs["info"].publish(String(data=services.to_json(info)))
    go = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    pubs["cmd"].publish(cv.command_to_msg(go, cv.stamp_from_ns(far)))
    if now_ns > 2 * 10**9:
        pubs["cmd"].publish(cv.command_to_msg(go, cv.stamp_from_ns(now_ns - 10**9)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--domain-id", type=int, default=98)
    ap.add_argument("--policy", choices=("scripted", "learned"), default="scripted")
    ap.add_argument("--real-time-factor", type=float, default=5.0, help="lockstep cap")
    ap.add_argument("--sim-cache-size", type=int, default=4)
    ap.add_argument("--restart-every", type=int, default=20, help="cycles between restarts")
    ap.add_argument(
        "--restart-nodes", nargs="+", choices=NODES, default=list(NODES), help="restarted in turn"
    )
    ap.add_argument("--rss-every", type=float, default=5.0, help="s between RSS samples")
    ap.add_argument("--warmup-s", type=float, default=60.0, help="per process (wall s)")
    ap.add_argument("--min-life-s", type=float, default=240.0, help="for RSS growth (wall s)")
    ap.add_argument("--out", type=Path, default=None, help="JSON summary")
    ap.add_argument(
        "--trace-dir",
        type=Path,
        default=None,
        help="the nodes' per-frame event traces go here; their per-hop latencies join the summary",
    )
    args = ap.parse_args(argv)

    from grasp_bringup.processes import start_node, stop_children
    from grasp_bringup.stack_client import StackClient
    from grasp_msgs_py import contract

    contract.apply_ros_env(args.domain_id)
    overrides = {
        "sim_node": [
            f"real_time_factor:={args.real_time_factor}",
            f"sim_cache_size:={args.sim_cache_size}",
        ],
        "perception_node": [],
        "policy_node": [f"policy:={args.policy}", "fallback_scripted:=true"],
    }
    if args.trace_dir is not None:
        for exe in overrides:
            overrides[exe].append(f"trace_dir:={args.trace_dir.resolve()}")

    def start(exe: str):
        return start_node(exe, args.domain_id, PARAMS, overrides[exe], keep=100)

    children = {exe: start(exe) for exe in NODES}
    rss: dict[str, list[dict]] = {exe: [] for exe in NODES}  # per process: samples
    started = {exe: time.monotonic() for exe in NODES}
    client = StackClient(domain_id=args.domain_id, name="soak")
    stop = threading.Event()

    def sample() -> None:
        while not stop.wait(args.rss_every):
            for exe, c in list(children.items()):
                kb = rss_kb(c.proc.pid)
                if kb is None:
                    continue
                series = rss[exe]
                if not series or series[-1]["pid"] != c.proc.pid:
                    series.append({"pid": c.proc.pid, "t0": started[exe], "samples": []})
                series[-1]["samples"].append((time.monotonic() - started[exe], kb))

    sampler = threading.Thread(target=sample, daemon=True)
    summary: dict = {"args": {k: str(v) for k, v in vars(args).items()}, "cycles": 0}
    recoveries: list[dict] = []
    errors: list[str] = []
    t_start = time.monotonic()

    def alive() -> None:
        for exe, c in children.items():
            if c.returncode is not None:
                raise RuntimeError(f"{exe} died:\n" + "\n".join(c.tail))

    try:
        watch = Watch(client)
        client.wait_ready(120.0, alive)
        pubs = client.input_publishers(120.0)
        sampler.start()
        deadline = t_start + args.minutes * 60.0
        k = 0
        while time.monotonic() < deadline:
            alive()
            obj = OBJECTS[k % len(OBJECTS)]
            watch.begin_quiet()
            info = client.reset(object=obj, seed=k, timeout=300.0)
            watch.end_quiet()
            watch.mark(f"reset {obj}")
            ep = info["episode"]
            for until in (1.5, 2.5):
                c = client.wait_for(lambda d, e=ep, u=until: d["episode"] == e and d["t"] >= u, 120)
                if c is None:
                    raise RuntimeError(f"episode {ep} ({obj}) does not advance to {until} s")
                if until == 1.5:
                    client.disturb(kind="push", vector=[0.0, 0.6, 0.0], frame="palm")
                    watch.mark("push")
                    inject_bad(client, pubs, watch.contacts[-1][1])
                    watch.mark("bad input")
            k += 1
            summary["cycles"] = k
            if k % args.restart_every == 0:  # mid-episode, while the stack is driving the hand
                order = args.restart_nodes
                exe = order[(k // args.restart_every - 1) % len(order)]
                watch.begin_quiet()
                stop_children([children[exe]], 5.0, print)
                if children[exe].returncode != 0:
                    errors.append(f"{exe} exited {children[exe].returncode} on SIGINT")
                with watch.lock:
                    if exe == "sim_node":  # the new timeline's stamps repeat the old one's
                        watch.commands.clear()
                    n_contacts = len(watch.contacts)
                children[exe] = start(exe)
                started[exe] = time.monotonic()
                t_restart = time.monotonic()
                client.wait_ready(120.0, alive)
                first_ns, steady_ns = watch.steady_after(n_contacts, 120.0)
                with watch.lock:
                    t_first = watch.contacts[n_contacts][0]
                watch.end_quiet()
                watch.mark(f"restarted {exe}")
                recoveries.append(
                    {
                        "node": exe,
                        "cycle": k,
                        "wall_s_to_first_period": t_first - t_restart,
                        "periods": (steady_ns - first_ns) / PERIOD_NS,
                    }
                )
                print(f"[soak] restarted {exe}: {recoveries[-1]}", flush=True)
            watch.begin_quiet()
            res = client.lift_test(test="shake" if k % 3 == 2 else "lift", seed=k)
            watch.end_quiet()
            watch.mark("lift test")
            print(
                f"[soak] {time.monotonic() - t_start:7.1f} s cycle {k}: {obj} "
                f"{'held' if res['success'] else res['reason']}",
                flush=True,
            )
    except Exception as e:  # noqa: BLE001 - the summary says what failed
        errors.append(f"{type(e).__name__}: {e}")
        for exe, c in children.items():
            print(f"--- {exe} (last lines)\n" + "\n".join(list(c.tail)[-25:]), flush=True)
    finally:
        stop.set()
        summary["wall_s"] = time.monotonic() - t_start
        summary["stalls"] = watch.stalls(t_start) if "watch" in locals() else None
        summary["sim_slow"] = watch.slow_periods(t_start) if "watch" in locals() else None
        summary["trace"] = None
        summary["recoveries"] = recoveries
        summary["max_recovery_periods"] = max((r["periods"] for r in recoveries), default=None)
        summary["stats"] = dict(client.stats)
        growth = {}
        for exe, series in rss.items():
            out = []
            for s in series:
                pts = [(t, kb) for t, kb in s["samples"] if t >= args.warmup_s]
                life = s["samples"][-1][0] if s["samples"] else 0.0
                if len(pts) >= 2 and life >= args.min_life_s:
                    out.append(
                        {
                            "pid": s["pid"],
                            "life_s": life,
                            "rss_mb_after_warmup": pts[0][1] / 1024,
                            "rss_mb_last": pts[-1][1] / 1024,
                            "growth_pct": 100.0 * (pts[-1][1] - pts[0][1]) / pts[0][1],
                            "samples_mb": [(round(t, 1), round(kb / 1024, 1)) for t, kb in pts],
                        }
                    )
            last = series[-1]["samples"][-1][1] / 1024 if series and series[-1]["samples"] else None
            growth[exe] = {"processes": out, "rss_mb_now": last}
        summary["rss"] = growth
        summary["errors"] = errors
        client.close()
        stop_children(list(children.values()), 5.0, print)
        if args.trace_dir is not None:  # the nodes flush their traces as they exit
            summary["trace"] = frame_trace.hops(args.trace_dir, STALL_S)
    text = json.dumps(summary, indent=1, default=str)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "wall_s",
                    "cycles",
                    "stalls",
                    "sim_slow",
                    "trace",
                    "max_recovery_periods",
                    "rss",
                    "errors",
                )
            },
            indent=1,
            default=str,
        )
    )
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
