"""Print stretched copies of the training objects as `grasp_train`'s `env.objects` names them.

Each axis of a training object is scaled by a factor drawn log-uniformly (width and depth in
0.6-1.5, height in 0.6-2.6; in about a third of the copies the depth takes the width's factor),
and a copy is kept where the hand can wrap it: its narrower side 4.5-10.5 cm, its wider side at
most 13 cm, its height 5-27 cm (the unseen YCB set spans 4.9-10.4 cm and 6.7-26.9 cm). The
32 copies a recipe candidate tried (docs/design_notes.md, "The candidates") are

    python scripts/object_variants.py --per-object 8 --seed 0
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from grasp_sim_node.objects import TRAIN_OBJECTS, load_object

LOW = np.log([0.6, 0.6, 0.6])
HIGH = np.log([1.5, 1.5, 2.6])
NARROW_M = (0.045, 0.105)  # the narrower horizontal side
WIDE_MAX_M = 0.13
HEIGHT_M = (0.05, 0.27)
SAME_WIDTH = 0.3  # share of copies whose depth takes the width's factor


def extents(name: str) -> np.ndarray:
    """The object's bounding-box size (m) along its body axes."""
    v = load_object(name).visual_vertices
    return v.max(0) - v.min(0)


def variants(per_object: int, seed: int) -> list[str]:
    """`per_object` kept copies of each training object, in TRAIN_OBJECTS order."""
    rng = np.random.default_rng(seed)
    out = []
    for base in TRAIN_OBJECTS:
        size = extents(base)
        kept = 0
        while kept < per_object:
            s = np.round(np.exp(rng.uniform(LOW, HIGH)), 2)
            if rng.random() < SAME_WIDTH:
                s[1] = s[0]
            e = size * s
            narrow, wide = min(e[:2]), max(e[:2])
            if not (NARROW_M[0] <= narrow <= NARROW_M[1] and wide <= WIDE_MAX_M):
                continue
            if not HEIGHT_M[0] <= e[2] <= HEIGHT_M[1]:
                continue
            out.append(f"{base}@{s[0]:g}x{s[1]:g}x{s[2]:g}")
            kept += 1
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-object", type=int, default=8, help="copies of each training object")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.per_object < 1:
        ap.error("--per-object must be >= 1")
    print(json.dumps(variants(args.per_object, args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
