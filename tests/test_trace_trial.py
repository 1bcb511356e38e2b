"""scripts/trace_trial.py (the README's one-trial timeline) prints the trial it is asked for and
refuses an index outside the batch it is given."""

from __future__ import annotations

import re

import pytest
from script_module import load_script


def load():
    return load_script("trace_trial")


def test_trace_trial_prints_the_chosen_trial_of_the_batch(capsys):
    trace = load()
    assert trace.main(["cube", "static", "1", "--trials", "2", "--every", "100"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("t=")]
    assert [re.match(r"t=(\S+)", x).group(1) for x in lines] == ["0.04", "4.04"]
    assert all("obj_palm=" in x and "inner=" in x for x in lines)
    with pytest.raises(SystemExit):
        trace.main(["cube", "static", "5", "--trials", "2", "--first-trial", "0"])  # batch 0-1


def test_a_reactive_trace_shows_the_push_and_how_upright_the_object_is(capsys):
    trace = load()
    assert (
        trace.main(["006_mustard_bottle", "reactive", "0", "--trials", "1", "--every", "25"]) == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert sum(x.endswith(" pushed") for x in out) == 1  # once, as the trial runner pushes
    ups = [
        float(re.search(r"up=(\S+)", x).group(1)) for x in out if x.startswith("t=") and "up=" in x
    ]
    assert ups and ups[0] == pytest.approx(1.0, abs=1e-3)  # the bottle starts standing


def test_the_default_batch_is_the_block_that_holds_the_index():
    trace = load()
    assert trace.batch(12, 10, None) == list(range(10, 20))  # the gate's training-object range
    assert trace.batch(102, 5, None) == list(range(100, 105))  # the selection's key trials
    assert trace.batch(3, 10, 2) == list(range(2, 12))  # --first-trial as given
