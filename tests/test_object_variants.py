"""scripts/object_variants.py: the training objects' stretched copies a config lists."""

from __future__ import annotations

import json

from script_module import load_script

from grasp_sim_node.objects import TRAIN_OBJECTS, base_name, load_object


def test_variants_are_seeded_within_the_bounds_and_load(capsys):
    mod = load_script("object_variants")
    names = mod.variants(2, seed=3)
    assert names == mod.variants(2, seed=3) != mod.variants(2, seed=4)
    assert [base_name(n) for n in names] == [b for b in TRAIN_OBJECTS for _ in range(2)]
    for n in names:
        v = load_object(n).visual_vertices
        e = v.max(0) - v.min(0)
        assert mod.NARROW_M[0] <= min(e[:2]) <= mod.NARROW_M[1] + 1e-9
        assert max(e[:2]) <= mod.WIDE_MAX_M + 1e-9
        assert mod.HEIGHT_M[0] <= e[2] <= mod.HEIGHT_M[1] + 1e-9
    assert mod.main(["--per-object", "2", "--seed", "3"]) == 0
    assert json.loads(capsys.readouterr().out) == names
