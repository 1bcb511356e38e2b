"""What tells a stall apart: the simulator's own timing of lockstep periods (work, then the wait
for the answer) and every node's long collector pauses, both on the system-wide clock."""

import gc
import time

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
