"""The diagnostic scripts the README cites run, print what they say, and refuse bad arguments."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_round_grip_probe_holds_with_an_open_finger_3(capsys):
    """Fingers 1 and 2 and the palm hold the tennis ball through the lift test."""
    probe = load("round_grip_probe")
    assert probe.main(["056_tennis_ball", "--f3", "0.0", "--offsets", "0.0"]) == 0
    out = capsys.readouterr().out
    assert "f3 target 0.00 rad: 1/1 lifts; grip lasted 10.0 s" in out
    with pytest.raises(SystemExit):
        probe.main(["056_tennis_ball", "--f3", "3.0"])  # beyond the proximal range


def test_trace_trial_prints_the_chosen_trial_of_the_batch(capsys):
    trace = load("trace_trial")
    assert trace.main(["cube", "static", "1", "--trials", "2", "--every", "100"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("t=")]
    assert [re.match(r"t=(\S+)", x).group(1) for x in lines] == ["0.04", "4.04"]
    assert all("obj_palm=" in x and "inner=" in x for x in lines)
    with pytest.raises(SystemExit):
        trace.main(["cube", "static", "5", "--trials", "2"])  # not in the batch 0-1


def test_lift_phase_probe_counts_both_ways(capsys):
    probe = load("lift_phase_probe")
    assert probe.main(["--objects", "cube", "--trials", "1", "--lift-seconds", "0.4"]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    assert re.fullmatch(r"cube\s+[01]/1\s+[01]/1", row), row
    with pytest.raises(SystemExit):
        probe.main(["--trials", "0"])
