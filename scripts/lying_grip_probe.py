"""Can the hand, at its fixed height, lift an object lying on its side at all?

The reactive push knocks the tall objects over (`scripts/topple_probe.py`); the gate's reactive
line needs most of them lifted again. Scripted best-case grasps, no policy: the object lies on
the ground (a quarter turn about body x or body y, then each `--yaws` about world z) centred on
the palm's axis at several `--offsets` along the palm's y, its nearest collision vertex `--gap`
in front of the palm; the spread goes to each `--spreads`, fingers 1 and 2 close fully and
finger 3 to each `--f3`; after 1.6 s the lift test runs. Prints, per object, how many of the
grasps lift and the best few:

    python scripts/lying_grip_probe.py 004_sugar_box 010_potted_meat_can 021_bleach_cleanser \
        022_windex_bottle 036_wood_block

Upright, the same grasps (`--upright`) are the control: what the hand lifts when nothing fell.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np
from round_grip_probe import add_grip_args, check_f3, close_and_test  # scripts/, beside this

from grasp_learning.evaluate import resolve_objects
from grasp_msgs_py import hand
from grasp_sim_node import lift, placement
from grasp_sim_node.sim import GraspSim, quat_to_mat

UPRIGHT = {"upright": None}
TIPS = {"on body y": 0.0, "on body x": np.pi / 2}  # the quarter turn's axis: which side is down


def start_pose(spec, tip: float | None, yaw: float, offset: float, gap: float):
    """(xy, z, quat) of the object's body origin for one grasp: nearest vertex `gap` ahead of the
    palm along its normal (+x at home), `offset` along the palm's y, resting on the ground."""
    quat = placement.orientation(yaw, tip)
    verts = np.concatenate(spec.convex_parts) @ quat_to_mat(quat).T
    _, palm = hand.palm_pose_world(np.zeros(4))
    xy = np.array([palm[0] + gap - verts[:, 0].min(), palm[1] + offset])
    return xy, placement.rest_height(spec, quat), quat


def top_height(spec, tip: float | None) -> float:
    """Height (m) of the object's highest collision vertex, resting on the ground."""
    quat = placement.orientation(0.0, tip)
    z = np.concatenate(spec.convex_parts) @ quat_to_mat(quat)[2]
    return placement.rest_height(spec, quat) + float(z.max())


def probe(spec, args, upright: bool) -> list[tuple[tuple, lift.LiftResult]]:
    """(grasp parameters, result) of every combination, in one batch."""
    tips = UPRIGHT if upright else TIPS
    combos = list(itertools.product(tips.items(), args.yaws, args.offsets, args.spreads, args.f3))
    n = len(combos)
    sim = GraspSim([spec], n)
    poses = [start_pose(spec, t, y, o, args.gap) for (_, t), y, o, _, _ in combos]
    sim.reset(
        np.arange(n),
        np.zeros(n, int),
        np.array([p[0] for p in poses]),
        obj_z=np.array([p[1] for p in poses]),
        obj_quat=np.array([p[2] for p in poses]),
    )
    closed = hand.PROX_RANGE[1]
    targets = np.array([[s, closed, closed, f3] for *_, s, f3 in combos])
    results = close_and_test(sim, targets, args.shake)
    return list(zip(combos, results, strict=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("objects", nargs="+", help="as grasp_eval's: train, test, all, names, meshes")
    ap.add_argument("--yaws", type=float, nargs="+", default=[0.0, 0.785, 1.571, 2.356],
                    help="yaws about world z after the tip (rad)")  # fmt: skip
    ap.add_argument("--offsets", type=float, nargs="+", default=[-0.02, 0.0, 0.02],
                    help="object offsets along the palm's y (m)")  # fmt: skip
    ap.add_argument("--spreads", type=float, nargs="+", default=[0.0, 1.571],
                    help="spread targets (rad)")  # fmt: skip
    add_grip_args(ap, [1.4, 2.44])
    ap.add_argument("--upright", action="store_true", help="the control: objects upright")
    args = ap.parse_args(argv)
    check_f3(ap, args.f3)
    hi = hand.PROX_RANGE[1]
    test = "shake" if args.shake else "lift"
    print(f"palm at {hand.palm_pose_world(np.zeros(4))[1][2] * 100:.1f} cm; fingers 1 and 2 "
          f"closed to {hi:.2f} rad; {test} test")  # fmt: skip
    for spec in resolve_objects(args.objects):
        rows = probe(spec, args, args.upright)
        ok = [(c, r) for c, r in rows if r.success]
        print(f"\n{spec.name}: {len(ok)}/{len(rows)} {test}s "
              f"({'upright' if args.upright else 'lying'})")  # fmt: skip
        for side, tip in (UPRIGHT if args.upright else TIPS).items():
            res = [r for c, r in rows if c[0][0] == side]
            print(f"  {side}: {sum(r.success for r in res)}/{len(res)}; top at "
                  f"{top_height(spec, tip) * 100:.1f} cm; grips lasted up to "
                  f"{max(r.time_held for r in res):.1f} s")  # fmt: skip
        for (side, _), yaw, off, spread, f3 in [c for c, _ in ok][:4]:
            print(f"    lifted: {side}, yaw {yaw:.2f}, offset {off:+.2f} m, spread {spread:.2f}, "
                  f"f3 {f3:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
