"""Can the hand hold a small round object at all, and with which finger-3 target?

Scripted best-case grasps, no policy: the object stands against the palm (its centre `--gap`
in front of the palm's surface plus its radius, at several offsets along the palm's y), fingers
1 and 2 close fully, finger 3 closes to each target of `--f3`; after 1.6 s the lift test (with
`--shake`, the shake test) runs. Prints, per finger-3 target, how many of the offsets pass and
how long the grip lasted:

    python scripts/round_grip_probe.py 017_orange 056_tennis_ball 055_baseball 016_pear --shake
"""

from __future__ import annotations

import argparse

import numpy as np

from grasp_learning.evaluate import resolve_objects
from grasp_msgs_py import hand
from grasp_sim_node import lift
from grasp_sim_node.sim import GraspSim

CLOSE_STEPS = 40  # control steps (1.6 s) of closing before the test


def close_and_test(sim: GraspSim, targets: np.ndarray, shake: bool) -> list[lift.LiftResult]:
    """Hold the wrist still with finger targets (n, 4) for CLOSE_STEPS, then the lift (or shake)
    test in every environment."""
    for _ in range(CLOSE_STEPS):
        sim.set_command(np.zeros((sim.n_envs, 3)), targets)
        sim.step()
    return lift.lift_test(sim, shake=shake)


def add_grip_args(ap: argparse.ArgumentParser, f3: list[float]) -> None:
    """--f3 (default `f3`), --gap and --shake, as both grip probes take them."""
    ap.add_argument("--f3", type=float, nargs="+", default=f3,
                    help="finger-3 proximal targets (rad)")  # fmt: skip
    ap.add_argument("--gap", type=float, default=0.004, help="object surface to palm (m)")
    ap.add_argument("--shake", action="store_true", help="the shake test instead of the lift")


def check_f3(ap: argparse.ArgumentParser, f3: list[float]) -> None:
    lo, hi = hand.PROX_RANGE
    if any(not lo <= p <= hi for p in f3):
        ap.error(f"--f3 targets must lie in the proximal range [{lo:g}, {hi:.3f}] rad")


def probe(
    spec, f3_targets: list[float], offsets: list[float], gap: float, shake: bool = False
) -> list[tuple[float, float, lift.LiftResult]]:
    """(finger-3 target, offset, result) of each scripted grasp, all in one batch."""
    combos = [(p3, y) for p3 in f3_targets for y in offsets]
    n = len(combos)
    sim = GraspSim([spec], n)
    rot, pos = hand.palm_pose_world(np.zeros(4))  # the wrist at home
    r = spec.radius
    xy = np.array([pos[:2] + rot[:2, :2] @ np.array([r + gap, y]) for _, y in combos])
    sim.reset(np.arange(n), np.zeros(n, int), xy)
    closed = hand.PROX_RANGE[1]
    targets = np.array([[0.0, closed, closed, p3] for p3, _ in combos])
    results = close_and_test(sim, targets, shake)
    return [(p3, y, res) for (p3, y), res in zip(combos, results, strict=True)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("objects", nargs="+", help="as grasp_eval's: train, test, all, names, meshes")
    add_grip_args(ap, [0.0, 0.8, 1.4, 2.0, 2.44])
    ap.add_argument("--offsets", type=float, nargs="+", default=[-0.02, -0.01, 0.0, 0.01, 0.02],
                    help="object offsets along the palm's y (m)")  # fmt: skip
    args = ap.parse_args(argv)
    check_f3(ap, args.f3)
    hi = hand.PROX_RANGE[1]
    test = "shake" if args.shake else "lift"
    print(f"fingers 1 and 2 closed to {hi:.2f} rad; {len(args.offsets)} offsets along the palm's "
          f"y; {test} test (rise, hold to {lift.DURATION:g} s)")  # fmt: skip
    for spec in resolve_objects(args.objects):
        rows = probe(spec, args.f3, args.offsets, args.gap, args.shake)
        print(f"\n{spec.name}: radius {spec.radius * 100:.1f} cm, height "
              f"{spec.height * 100:.1f} cm, mass {spec.mass * 1000:.0f} g")  # fmt: skip
        for p3 in args.f3:
            res = [r for q, _, r in rows if q == p3]
            ok = sum(r.success for r in res)
            held = ", ".join(f"{r.time_held:.1f}" for r in res)
            print(f"  f3 target {p3:4.2f} rad: {ok}/{len(res)} {test}s; grip lasted {held} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
