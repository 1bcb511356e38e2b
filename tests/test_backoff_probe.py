"""scripts/backoff_probe.py: the variants run through the trial runner and print their figures."""

from __future__ import annotations

import pytest
from script_module import load_script


def test_each_back_off_variant_runs_the_close_fingers_trials(capsys):
    probe = load_script("backoff_probe")
    args = ["--steps", "0", "2", "--open-still", "--objects", "cube", "--trials", "1"]
    assert probe.main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "close-fingers trials 100-100 of cube" in lines[0]
    got = [ln.split(":")[0] for ln in lines[1:]]
    assert got == [
        "K= 0 (0.00 s)",
        "K= 2 (0.08 s)",
        "K= 0 (0.00 s, then still while reopening)",
        "K= 2 (0.08 s, then still while reopening)",
    ]
    assert all("(n 1)" in ln for ln in lines[1:])


def test_a_negative_back_off_names_itself(capsys):
    with pytest.raises(SystemExit):
        load_script("backoff_probe").main(["--steps", "-1"])
    assert "--steps" in capsys.readouterr().err
