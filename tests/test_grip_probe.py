"""scripts/grip_probe.py: its wrapper closes only the chosen fingers, only at the end and only
where the object touches the hand."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest
from script_module import load_script

from grasp_msgs_py import actions


def load():
    return load_script("grip_probe")


class Constant:
    def reset(self, env_ids=None) -> None:
        pass

    def __call__(self, obs):
        return np.full((len(obs), actions.ACTION_SIZE), 0.25)


def _env(*touching: bool):
    """A stand-in env whose object touches the hand (one geom contact) where `touching`."""
    counts = np.zeros((len(touching), 3), int)
    counts[list(touching), 0] = 1
    return SimpleNamespace(last_contacts=SimpleNamespace(geom_counts=counts))


def test_the_fingers_close_from_the_step_on_where_the_object_touches():
    probe = load()
    f3 = actions.ACTION_NAMES.index("f3")
    wrapped = probe.CloseAtTheEnd(Constant(), from_step=2, fingers=[f3])
    wrapped.reset()
    obs = np.zeros((2, 3))
    np.testing.assert_array_equal(wrapped(obs), 0.25)  # nothing seen yet
    wrapped.on_step(0, _env(True, False), None)
    np.testing.assert_array_equal(wrapped(obs), 0.25)  # step 1: before from_step
    wrapped.on_step(1, _env(True, False), None)
    a = wrapped(obs)
    assert a[0, f3] == 1.0  # env 0: finger 3 closed, everything else the policy's
    np.testing.assert_array_equal(np.delete(a[0], f3), 0.25)
    np.testing.assert_array_equal(a[1], 0.25)  # env 1 does not touch
    wrapped.reset()
    np.testing.assert_array_equal(wrapped(obs), 0.25)


@pytest.mark.slow
def test_the_probe_prints_both_runs_of_the_same_trials(capsys):
    probe = load()
    argv = ["--objects", "cube", "--first-trial", "10", "--trials", "2", "--tests", "lift"]
    assert probe.main(argv) == 0
    out = capsys.readouterr().out
    for label in ("policy", "f1\\+f2\\+f3 closed"):
        assert re.search(rf"all: {label}\s+static lift \d/2 \(\d+ %\)", out)
    for bad in (["--fingers", "f4"], ["--tests", "drop"], ["--last", "0"]):
        with pytest.raises(SystemExit):
            probe.main(bad)
