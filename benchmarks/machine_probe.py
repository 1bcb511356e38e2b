"""How fast this machine is right now: fixed work, timed, so runs of different hours compare.

The 2-core machines of this project differ between sessions and drift within one (the same
`mj_step` from the same state has taken 19 us and 35 us minutes apart). Every throughput figure
is therefore printed beside this probe: MuJoCo stepping the project's scene (the cube resting
on the ground, the hand at home) from one fixed state, on one core and on both cores at once
(two processes), the fastest and the median of `repeats` blocks of 100 steps. The work is the
same in every run of one scene, so a slower reading means a slower machine, not slower code
(the scene is the project's own: readings of commits that changed `scene.py` do not compare).

    python benchmarks/machine_probe.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

SETTLE_STEPS = 300  # the cube comes to rest on the ground before the fixed state is taken
BLOCK = 100  # mj_step calls per timed block


def _step_times(repeats: int) -> list[float]:
    """Microseconds per mj_step of `repeats` blocks, each from the same settled state."""
    import mujoco

    from grasp_sim_node import objects, scene

    m = scene.build_models([objects.make_cube()])[0]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(SETTLE_STEPS):
        mujoco.mj_step(m, d)
    start = mujoco.MjData(m)
    mujoco.mj_copyData(start, m, d)
    out = []
    for _ in range(repeats):
        mujoco.mj_copyData(d, m, start)
        t0 = time.perf_counter()
        for _ in range(BLOCK):
            mujoco.mj_step(m, d)
        out.append((time.perf_counter() - t0) / BLOCK * 1e6)
    return out


def _worker(repeats: int, conn) -> None:
    conn.send(_step_times(repeats))
    conn.close()


def probe(repeats: int = 15) -> dict:
    """{"one_core_us": (fastest, median), "two_cores_us": (fastest, median) of both processes}."""
    one = _step_times(repeats)
    ctx = mp.get_context("spawn")
    pipes, procs = [], []
    for _ in range(2):
        parent, child = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_worker, args=(repeats, child), daemon=True)
        p.start()
        child.close()
        pipes.append(parent)
        procs.append(p)
    both = [t for c in pipes for t in c.recv()]
    for p in procs:
        p.join(timeout=30)
    return {
        "one_core_us": [float(np.min(one)), float(np.median(one))],
        "two_cores_us": [float(np.min(both)), float(np.median(both))],
        "repeats": repeats,
    }


def describe(p: dict) -> str:
    (a, b), (c, d) = p["one_core_us"], p["two_cores_us"]
    return (
        f"machine probe (mj_step of one fixed state, fastest / median us): one core "
        f"{a:.1f} / {b:.1f}, both cores at once {c:.1f} / {d:.1f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15, help="timed blocks of 100 steps")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    print(f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    print(describe(probe(args.repeats)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
