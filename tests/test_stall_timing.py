"""What tells a stall apart: the simulator's own timing of lockstep periods (work, then the wait
for the answer), every node's long collector pauses and the nodes' per-frame event traces joined
into hops, all on the system-wide clock."""

import gc
import json
import os
import time

import pytest

from grasp_msgs_py import frame_trace as ft
from grasp_msgs_py.nodekit import GcWatch
from grasp_sim_node.period_timing import PeriodTiming


def test_a_period_is_timed_from_one_begin_to_the_next_of_the_same_key() -> None:
    t = PeriodTiming(bound_s=0.2)
    t.begin(10.0, 1, 0.0)
    t.end(10.01)
    t.begin(10.05, 1, 0.04)  # 10 ms of work, 40 ms waiting: not slow
    t.end(10.06)
    t.begin(10.36, 1, 0.08)  # 10 ms of work, 300 ms waiting: slow, waiting
    t.end(10.60)
    t.begin(10.61, 1, 0.12)  # 240 ms of work: slow, working
    d = t.as_dict()
    assert d["periods_timed"] == 3 and d["slow_periods"] == 2 and d["slow_periods_waiting"] == 1
    assert d["period_wall_max_ms"] == 310.0 and d["wait_wall_max_ms"] == 300.0
    assert d["work_wall_max_ms"] == 240.0
    first, second = d["slow_recent"]
    assert (first["wall"], first["sim_s"], first["wait_ms"]) == (10.05, 0.08, 300.0)
    assert second["work_ms"] == 240.0 and second["sim_s"] == 0.12


def test_no_period_spans_a_reset_an_unfinished_period_or_an_untimed_key() -> None:
    t = PeriodTiming(bound_s=0.2)
    t.begin(0.0, 1, 0.0)
    t.end(0.01)
    t.begin(5.0, 2, 0.0)  # a new episode: the 5 s between are not a period
    t.begin(9.0, 2, 0.04)  # the period before never ended (a reset broke it off)
    t.end(9.01)
    t.stop()  # the interaction is over
    t.begin(20.0, 2, 8.0)
    t.end(20.01)
    t.begin(30.0, None, 8.04)  # an untimed period (a finished episode's /grasp/step)
    t.begin(40.0, None, 8.08)
    d = t.as_dict()
    assert d["periods_timed"] == 0 and d["slow_periods"] == 0 and d["slow_recent"] == []


def test_the_recent_slow_periods_are_bounded() -> None:
    t = PeriodTiming(bound_s=0.2, keep=3)
    for k in range(10):
        t.begin(float(k), 1, k * 0.04)
        t.end(k + 0.5)
    d = t.as_dict()
    assert d["slow_periods"] == 9 and len(d["slow_recent"]) == 3
    assert [p["sim_s"] for p in d["slow_recent"]] == [0.28, 0.32, 0.36]


def test_long_collector_pauses_are_kept_with_their_start() -> None:
    watch = GcWatch(slow_ms=0.0, keep=2)
    watch.start()
    try:
        junk = [[i] for i in range(200_000)]  # tracked objects a full collection must scan
        t0 = time.monotonic()
        for _ in range(3):
            gc.collect()
        del junk
    finally:
        gc.callbacks.remove(watch._on_gc)
    d = watch.as_dict()
    assert d["gc_collections"] >= 3 and d["gc_max_ms"] > 0.0  # and the automatic ones
    assert len(d["gc_slow_recent"]) == 2  # the last `keep`: two of the full collections
    for p in d["gc_slow_recent"]:
        assert p["gen"] == 2 and p["ms"] > 0.0 and t0 - 1e-3 <= p["wall"] <= time.monotonic()
    quiet = GcWatch(slow_ms=1e9)
    quiet.start()
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(quiet._on_gc)
    assert quiet.as_dict()["gc_collections"] >= 1 and quiet.as_dict()["gc_slow_recent"] == []


def _write(trace_dir, name: str, pid: int, rows: list[tuple[str, int, float]]) -> None:
    """A node's trace file: (event, stamp in ms of sim time, wall ms)."""
    lines = ["event,stamp_ns,mono_ns"] + [f"{e},{int(s * 1e6)},{int(t * 1e6)}" for e, s, t in rows]
    (trace_dir / f"{name}-{pid}.csv").write_text("\n".join(lines) + "\n")


def test_the_frame_trace_names_the_hop_a_slow_frame_waited_on(tmp_path) -> None:
    # frame 40 ms: every hop a few ms; frame 80 ms: the command takes 300 ms to reach the sim
    _write(
        tmp_path,
        "sim_node",
        1,
        [(ft.FRAME, 40, 1000), (ft.CMD_IN, 40, 1010), (ft.WAKE, 40, 1011)]
        + [(ft.FRAME, 80, 1020), (ft.REPUBLISH, 80, 1120), (ft.FRAME, 80, 1120)]
        + [(ft.CMD_IN, 80, 1327), (ft.WAKE, 80, 1328), (ft.FRAME, 120, 1330)],
    )
    _write(
        tmp_path,
        "perception_node",
        2,
        [("cloud0_in", 40, 1001), (ft.JS_IN, 40, 1001), ("cloud1_in", 40, 1002)]
        + [(ft.OBS_OUT, 40, 1005), (ft.JS_IN, 80, 1020.5)]
        + [("cloud1_in", 80, 1021), ("cloud0_in", 80, 1023), (ft.OBS_OUT, 80, 1025)]
        + [("cloud0_in", 80, 1121), (ft.OBS_REPEAT, 80, 1121)]
        + [("cloud0_in", 120, 1331)],  # frame 120's second cloud never came
    )
    (tmp_path / "perception_node-2.csv").open("a").write("obs_out,12")  # a line cut short
    _write(
        tmp_path,
        "policy_node",
        3,
        [(ft.OBS_IN, 40, 1006), (ft.CMD_OUT, 40, 1008), (ft.OBS_IN, 80, 1026)]
        + [(ft.CMD_OUT, 80, 1027), (ft.OBS_IN, 80, 1122), (ft.CMD_REPEAT, 80, 1122)],
    )
    h = ft.hops(tmp_path, slow_s=0.2)
    assert h["files"] == 3 and h["frames"] == 3 and h["republished"] == 1
    assert h["slow_frames"] == 1 and h["slow_by_worst_hop"] == {"policy_to_sim": 1}
    (slow,) = h["slow_recent"]
    assert slow["stamp_s"] == 0.08 and slow["round_ms"] == 308.0
    assert slow["sim_to_perception"] == 3.0  # the later camera's cloud, its first delivery
    assert slow["joint_state"] == 0.5 and slow["perception"] == 2.0  # from the complete pair
    assert slow["policy"] == 1.0 and slow["policy_to_sim"] == 300.0
    assert h["hops"]["policy_to_sim"]["max_ms"] == 300.0 and h["hops"]["policy_to_sim"]["n"] == 2
    assert h["hops"]["policy_to_sim"]["over_slow"] == 1
    assert h["lost"] == {"cloud_pair": 1, "observation": 0, "command": 0}


def test_a_restarted_simulator_is_joined_only_within_its_own_lifetime(tmp_path) -> None:
    # both simulator processes published a frame stamped 40 ms; the policy answered each
    _write(tmp_path, "sim_node", 1, [(ft.FRAME, 40, 1000), (ft.CMD_IN, 40, 1004)])
    _write(tmp_path, "sim_node", 9, [(ft.FRAME, 40, 5000), (ft.CMD_IN, 40, 5400)])
    _write(tmp_path, "policy_node", 3, [(ft.CMD_OUT, 40, 1003), (ft.CMD_OUT, 40, 5001)])
    h = ft.hops(tmp_path, slow_s=0.2)
    assert h["frames"] == 2
    assert h["hops"]["policy_to_sim"]["n"] == 2 and h["hops"]["policy_to_sim"]["max_ms"] == 399.0


def test_a_hop_s_p99_never_exceeds_its_max(tmp_path) -> None:
    # policy_to_sim 2.0 and 2.14 ms: p99 2.1386 -> 2.14, the max must not round below it
    _write(
        tmp_path,
        "sim_node",
        1,
        [(ft.FRAME, 40, 1000), (ft.CMD_IN, 40, 1005.0), (ft.FRAME, 80, 1020)]
        + [(ft.CMD_IN, 80, 1025.14)],
    )
    _write(tmp_path, "policy_node", 3, [(ft.CMD_OUT, 40, 1003), (ft.CMD_OUT, 80, 1023)])
    hop = ft.hops(tmp_path, slow_s=0.2)["hops"]["policy_to_sim"]
    assert hop["n"] == 2 and hop["p99_ms"] <= hop["max_ms"] == 2.14, hop


def test_a_trace_is_off_without_a_directory_and_flushed_with_one(tmp_path) -> None:
    off = ft.Trace("", "sim_node")
    off.mark(ft.FRAME, 1)
    off.flush()
    assert not off.on and off.path is None
    on = ft.Trace(str(tmp_path / "t"), "policy_node")
    on.mark(ft.OBS_IN, 40_000_000)
    on.mark(ft.CMD_OUT, 40_000_000)
    assert on.path == tmp_path / "t" / f"policy_node-{os.getpid()}.csv"
    on.flush()
    assert [e for e, _, _ in ft.read(on.path)] == [ft.OBS_IN, ft.CMD_OUT]


def test_the_frame_trace_command_prints_the_hops_and_names_a_missing_directory(
    tmp_path, capsys
) -> None:
    _write(tmp_path, "sim_node", 1, [(ft.FRAME, 40, 1000), (ft.CMD_IN, 40, 1004)])
    assert ft.main([str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 1
    with pytest.raises(SystemExit):
        ft.main([str(tmp_path / "nope")])
    assert "nope: no such directory" in capsys.readouterr().err
