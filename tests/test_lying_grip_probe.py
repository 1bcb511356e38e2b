"""scripts/lying_grip_probe.py: its starts lie on the ground just ahead of the palm, and the
command counts the scripted grasps that lift."""

from __future__ import annotations

import re

import numpy as np
import pytest
from script_module import load_script

from grasp_msgs_py import hand
from grasp_sim_node import placement
from grasp_sim_node.sim import quat_to_mat


@pytest.fixture(scope="module")
def probe():
    return load_script("lying_grip_probe")


@pytest.fixture(scope="module")
def box():
    from grasp_learning.evaluate import resolve_objects

    (spec,) = resolve_objects(["004_sugar_box"])
    return spec


@pytest.mark.parametrize("side", ["on body y", "on body x"])
@pytest.mark.parametrize("yaw", [0.0, 0.785, 2.356])
def test_a_start_rests_on_the_ground_its_nearest_point_the_gap_ahead_of_the_palm(
    probe, box, side, yaw
):
    xy, z, quat = probe.start_pose(box, probe.TIPS[side], yaw, 0.01, 0.004)
    verts = np.concatenate(box.convex_parts) @ quat_to_mat(quat).T
    _, palm = hand.palm_pose_world(np.zeros(4))
    assert z + verts[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert xy[0] + verts[:, 0].min() == pytest.approx(palm[0] + 0.004)
    assert xy[1] == pytest.approx(palm[1] + 0.01)
    # lying: the body z axis is horizontal
    assert abs(quat_to_mat(quat)[2, 2]) < 1e-9


def test_the_sugar_box_lies_lower_on_its_broad_face_than_on_its_narrow_side(probe, box):
    broad, narrow = (probe.top_height(box, probe.TIPS[s]) for s in ("on body x", "on body y"))
    upright = probe.top_height(box, None)
    assert broad < hand.palm_pose_world(np.zeros(4))[1][2] < narrow < upright
    assert upright == pytest.approx(placement.rest_height(box, placement.orientation(0.0))
                                    + box.visual_vertices[:, 2].max(), abs=0.01)  # fmt: skip


def test_the_command_counts_the_grasps_that_lift(probe, capsys):
    args = ["cube", "--yaws", "0", "--offsets", "0", "--spreads", "0", "--f3", "1.4"]
    assert probe.main([*args, "--upright"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"cube: (\d)/1 lifts \(upright\)", out)
    assert m and m.group(1) == "1", out
    with pytest.raises(SystemExit):
        probe.main(["cube", "--f3", "3.0"])
