"""scripts/round_grip_probe.py: its scripted grasps hold a ball in the lift and are shaken."""

from __future__ import annotations

import pytest
from script_module import load_script

from grasp_learning.evaluate import resolve_objects


def test_a_scripted_grasp_lifts_the_baseball_and_the_shake_test_shakes_it():
    probe = load_script("round_grip_probe")
    (spec,) = resolve_objects(["055_baseball"])
    lifted = probe.probe(spec, [0.8], [0.0], 0.004)
    assert lifted[0][:2] == (0.8, 0.0) and lifted[0][2].success
    shaken = probe.probe(spec, [0.8], [0.0], 0.004, shake=True)
    assert shaken[0][2].shake and shaken[0][2].shake_forces  # forces were drawn and applied
    assert not lifted[0][2].shake and not lifted[0][2].shake_forces


def test_a_finger_3_target_outside_its_range_names_itself(capsys):
    probe = load_script("round_grip_probe")
    with pytest.raises(SystemExit):
        probe.main(["055_baseball", "--f3", "3.0"])
    assert "--f3" in capsys.readouterr().err
