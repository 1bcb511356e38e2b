"""scripts/view_probe.py: its recorder keeps each env's last step with an object point and the
object's start and end, and the command counts the trials that ended out of view."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest
from script_module import load_script

from grasp_msgs_py import obs_layout


def _env(valid, xy):
    obs = np.zeros((len(valid), obs_layout.SIZE), np.float32)
    obs[:, obs_layout.SLICES["valid"]] = np.asarray(valid, np.float32)[:, None]
    com = np.column_stack([np.asarray(xy, float), np.zeros(len(valid))])
    return SimpleNamespace(obs=obs, sim=SimpleNamespace(object_com=lambda: com))


def test_the_recorder_keeps_the_last_step_with_an_object_point():
    probe = load_script("view_probe")
    rec = probe.ViewRecorder()
    rec.on_step(0, _env([1, 1], [[0.1, 0.0], [0.2, 0.0]]), None)
    rec.on_step(1, _env([1, 0], [[0.2, 0.0], [0.5, 0.0]]), None)  # env 1 leaves the view
    rec.on_step(2, _env([0.5, 0], [[0.3, 0.0], [0.9, 0.0]]), None)
    assert rec.last_seen.tolist() == [2, 0]
    np.testing.assert_allclose(rec.start, [[0.1, 0.0], [0.2, 0.0]])
    np.testing.assert_allclose(rec.end, [[0.3, 0.0], [0.9, 0.0]])
    rec.on_step(0, _env([0, 0], [[0.0, 0.0], [0.0, 0.0]]), None)  # a new batch
    assert rec.last_seen.tolist() == [0, 0]
    np.testing.assert_allclose(rec.start, 0.0)


def test_the_command_counts_the_trials_that_ended_out_of_view(capsys):
    probe = load_script("view_probe")
    assert probe.main(["--objects", "cube", "--task", "slide", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    m = re.search(
        r"all: lifted (\d)/2; out of view for the last 1 s (\d), of them lifted (\d)", out
    )
    assert m, out
    lifted, out_of_view, lifted_out = map(int, m.groups())
    assert out_of_view == lifted_out == 0  # the rig sees all the floor the hand reaches
    for bad in (["--trials", "0"], ["--blind-s", "0"]):
        with pytest.raises(SystemExit):
            probe.main(bad)
