"""grasp_learning.ray_jobs, the one Ray layer of the study and the table: results reach the
driver, a failing task is reported per job, and a stop (Ctrl-C to the process group, SIGTERM to
the driver) ends grasp_table's Ray jobs at once, keeping what was stored."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grasp_learning import ray_jobs, table

pytestmark = pytest.mark.slow  # a local Ray instance takes seconds to start


def test_results_and_errors_reach_the_driver(monkeypatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)

    def _square_or_fail(x: int) -> int:  # local: shipped by value, tests/ is not on the path
        if x < 0:
            raise ValueError(f"negative {x}")
        return x * x

    got: dict = {}
    errors: dict = {}
    ray_jobs.run_tasks(
        _square_or_fail,
        [(k, (k,)) for k in (1, 2, -3, 4)],
        got.__setitem__,
        address=None,
        num_cpus=2,
        on_error=lambda k, e: errors.__setitem__(k, str(e)),
    )
    assert got == {1: 1, 2: 4, 4: 16}
    assert list(errors) == [-3] and "negative -3" in errors[-3]


def _ray_tasks_left() -> list[str]:
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if line.startswith("ray::run_job")]


@pytest.mark.parametrize(
    "to_group, sig", [(True, signal.SIGINT), (False, signal.SIGTERM)], ids=["ctrl_c", "sigterm"]
)
def test_a_stop_ends_the_table_jobs_and_keeps_the_stored_ones(tmp_path: Path, to_group, sig):
    """Ctrl-C reaches the whole process group (Ray's processes too); `kill` or `timeout`
    reaches the driver alone (the process pool this replaced hung there for good)."""
    out = tmp_path / "table"
    argv = [sys.executable, "-m", "grasp_learning.table", "--quick", "--objects", "cube"]
    argv += ["--rows", "static,reactive,close_fingers", "--out", str(out), "--workers", "2"]
    argv += ["--probe-repeats", "1", "--stack-trials", "0"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.setdefault("MUJOCO_GL", "egl")
    proc = subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True
    )
    trials = out / table.TRIALS_FILE
    try:
        deadline = time.monotonic() + 240
        while not (trials.exists() and trials.read_text().count("\n") >= 1):
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, "no job finished in 240 s"
            time.sleep(0.2)
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        t = time.monotonic()
        rc = proc.wait(timeout=60)
        stopped_in = time.monotonic() - t
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = proc.stdout.read().decode()
    assert rc == 130, text
    assert "rerun the same command to resume" in text, text
    assert stopped_in < 30, f"{stopped_in:.1f} s to stop"
    time.sleep(1.0)
    assert _ray_tasks_left() == []
    stored = [json.loads(line) for line in trials.read_text().splitlines() if line.strip()]
    assert 1 <= len(stored) < 12 and all(r["obj"] == "cube" for r in stored)
