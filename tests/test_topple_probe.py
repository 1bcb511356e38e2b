"""scripts/topple_probe.py: its recorder keeps each trial's largest tilt from the start, and the
command counts the toppled trials."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest
from script_module import load_script


def _env(*quats):
    q = np.array(quats, float)
    return SimpleNamespace(sim=SimpleNamespace(object_pose=lambda: (np.zeros((len(q), 3)), q)))


def test_the_recorder_keeps_the_largest_tilt_from_the_first_step():
    probe = load_script("topple_probe")
    rec = probe.TiltRecorder()
    h = np.sqrt(0.5)
    yawed = [h, 0, 0, h]  # a yaw tilts nothing
    rec.on_step(0, _env([1, 0, 0, 0], yawed), None)
    rec.on_step(1, _env([h, h, 0, 0], yawed), None)  # env 0: a quarter turn about x
    rec.on_step(2, _env([1, 0, 0, 0], [1, 0, 0, 0]), None)  # back up: the largest stays
    np.testing.assert_allclose(rec.max_deg, [90.0, 0.0], atol=1e-6)
    rec.on_step(0, _env([h, h, 0, 0], yawed), None)  # a new batch starts from its own pose
    np.testing.assert_allclose(rec.max_deg, [0.0, 0.0], atol=1e-6)


def test_the_command_counts_toppled_and_upright_trials(capsys):
    probe = load_script("topple_probe")
    assert probe.main(["--objects", "006_mustard_bottle", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"all: lifted (\d)/2; toppled (\d), of them lifted (\d); upright (\d)", out)
    assert m, out
    lifted, toppled, lifted_down, upright = map(int, m.groups())
    assert toppled + upright == 2 and lifted_down <= min(lifted, toppled)
    with pytest.raises(SystemExit):
        probe.main(["--toppled", "0"])


def test_a_still_hand_knocks_nothing_over_and_lifts_nothing(capsys):
    probe = load_script("topple_probe")
    assert probe.main(["--model", "still", "--objects", "cube", "--trials", "2"]) == 0
    out = capsys.readouterr().out
    assert "all: lifted 0/2; toppled 0, of them lifted 0; upright 2" in out, out


def test_a_push_alone_tips_a_tall_box_over_at_the_reactive_speed_but_not_at_a_crawl():
    probe = load_script("topple_probe")
    from grasp_learning.evaluate import resolve_objects

    (box,) = resolve_objects(["004_sugar_box"])
    assert (probe.pushed_alone(box, 1.25, 4) > 45.0).all()
    assert (probe.pushed_alone(box, 0.05, 4) < 10.0).all()


def test_push_speeds_are_checked_and_tabled(capsys):
    probe = load_script("topple_probe")
    assert probe.main(["--push-speeds", "1.25", "--objects", "cube", "--trials", "2"]) == 0
    assert re.search(r"cube\s+0\s+2", capsys.readouterr().out)
    for bad in ("fast", "0", "-1"):
        with pytest.raises(SystemExit):
            probe.main(["--push-speeds", bad])
