"""scripts/hold_probe.py: its wrapper stops only the wrist, only after the contacts have held."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest
from script_module import load_script

from grasp_msgs_py import actions, hand


def load():
    return load_script("hold_probe")


class Constant:
    def reset(self, env_ids=None) -> None:
        pass

    def __call__(self, obs):
        return np.full((len(obs), actions.ACTION_SIZE), 0.5)


def _env(*held: bool):
    """A stand-in env whose last contacts are secured (f3 and the palm inside) where `held`."""
    parts = np.zeros((len(held), len(hand.GRASP_PARTS)), bool)
    for e, h in enumerate(held):
        parts[e, [hand.GRASP_PARTS.index("f3"), hand.GRASP_PARTS.index("palm")]] = h
    return SimpleNamespace(last_contacts=SimpleNamespace(inner_parts=parts))


def test_the_wrist_stops_after_the_contacts_held_and_moves_again_when_they_end():
    probe = load()
    still = probe.StillWhileHeld(Constant(), after=2)
    still.reset()
    obs = np.zeros((2, 3))
    np.testing.assert_array_equal(still(obs), 0.5)  # nothing seen yet
    still.on_step(0, _env(True, False), None)
    np.testing.assert_array_equal(still(obs), 0.5)  # held one step: not yet
    still.on_step(1, _env(True, False), None)
    a = still(obs)
    np.testing.assert_array_equal(a[0, :3], 0.0)  # env 0: wrist still, fingers its own
    np.testing.assert_array_equal(a[0, 3:], 0.5)
    np.testing.assert_array_equal(a[1], 0.5)
    still.on_step(2, _env(False, True), None)
    np.testing.assert_array_equal(still(obs), 0.5)  # the hold ended; env 1 held only once
    still.reset()
    np.testing.assert_array_equal(still(obs), 0.5)


@pytest.mark.slow
def test_the_probe_prints_both_runs_of_the_same_trials(capsys):
    probe = load()
    assert probe.main(["--objects", "cube", "--first-trial", "10", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    for label in ("policy", "still while held"):
        assert re.search(rf"all: {label}\s+lift \d/2 secured lifts \d recovered \d", out)
    with pytest.raises(SystemExit):
        probe.main(["--after", "0"])
