"""Cost of `GraspSim` physics and cameras against bare MuJoCo on the same model and states.

Scenes: E environments with the four training objects in turn, each reset into the shallow-grasp
key state (the object pinched by the finger tips) and held closed, so the hand is in contact
(the costly case: contacts and constraint rows every substep). Every measurement block starts
from the same snapshot of the states; the best block is kept (the machine is shared).

Physics, per control step (20 substeps):
- `GraspSim.step()`: the simulator's path (timed forces, drive, `mujoco.batch` on its threads);
- bare `Batch.step(nstep=20)` of the simulator's own batch (same model, per-simulation fields);
- bare `mujoco.mj_step(m, d, 20)` looping over one MjData per environment (one thread), on
  `batch.get_model(e)` (a copy of that environment's model, its object's).
Cameras, per environment step (both cameras): `GraspSim.cast()` (ROI) and `cast(roi=False)`
(full frame; both Embree on the object, MuJoCo on the hand and ground) beside bare `Batch.ray`
calls of MuJoCo casting everything along the ROI's and the full frame's pixel rays.

    python benchmarks/sim_bench.py [--envs 1 8 16] [--min-time 1.0]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import mujoco
import numpy as np

from grasp_sim_node import key_states
from grasp_sim_node import objects as objmod
from grasp_sim_node.sim import GraspSim, quat_to_mat

EVERYTHING = np.array([1, 1, 0, 0, 0, 0], np.uint8)  # hand and ground (0), object visuals (1)

STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def contact_scenes(n_envs: int, seed: int = 0) -> tuple[GraspSim, np.ndarray]:
    """Shallow grasps of the training objects (env e holds object e % 4), fingers closing."""
    specs = [objmod.load_object(n) for n in objmod.TRAIN_OBJECTS]
    sim = GraspSim(specs, n_envs)
    targets = np.zeros((n_envs, 4))
    for e in range(n_envs):
        obj = e % len(specs)
        ks = key_states.shallow_grasp(np.random.default_rng([seed, e]), specs[obj])
        key_states.reset_to(sim, e, obj, ks)
        targets[e] = ks.close_targets
    sim.set_command(np.zeros((n_envs, 3)), targets)
    for _ in range(5):  # settle into the grasp
        sim.step()
    return sim, targets


def best_block(
    restore: Callable[[], None], step: Callable[[], None], steps: int, min_time: float
) -> float:
    """Best seconds per step over blocks of `steps` steps from the snapshot (>= 3 blocks)."""
    best, total, blocks = np.inf, 0.0, 0
    while blocks < 3 or total < min_time:
        restore()
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        dt = time.perf_counter() - t0
        best, total, blocks = min(best, dt / steps), total + dt, blocks + 1
    return best


def timed(fn: Callable[[], object], min_time: float) -> float:
    """Best seconds per call of a stateless call."""
    return best_block(lambda: None, fn, 5, min_time)


def bench_physics(sim: GraspSim, min_time: float) -> dict:
    b, n = sim.batch, sim.cfg.n_substeps
    snap = b.state.copy()

    def restore() -> None:
        b.state[:] = snap

    models = [b.get_model(e) for e in range(sim.n_envs)]
    datas = [b.get_data(e) for e in range(sim.n_envs)]
    snaps = []
    for m, d in zip(models, datas, strict=True):
        s = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, d, s, STATE)
        snaps.append(s)

    def restore_loop() -> None:
        for m, d, s in zip(models, datas, snaps, strict=True):
            mujoco.mj_setState(m, d, s, STATE)

    def loop_step() -> None:
        for m, d in zip(models, datas, strict=True):
            mujoco.mj_step(m, d, n)

    # same numbers on all three paths (one control step from the snapshot)
    restore()
    sim.step()
    q_sim = sim.qpos.copy()
    restore()
    b.step(nstep=n)
    q_batch = b.bind("qpos").copy()
    restore_loop()
    loop_step()
    q_loop = np.stack([d.qpos for d in datas])
    same = bool(np.array_equal(q_sim, q_batch) and np.array_equal(q_sim, q_loop))

    k = 10
    out = {
        "graspsim": best_block(restore, sim.step, k, min_time),
        "batch": best_block(restore, lambda: b.step(nstep=n), k, min_time),
        "mj_step": best_block(restore_loop, loop_step, k, min_time),
        "identical": same,
    }
    restore()
    sim.batch.forward()
    return out


def bench_cameras(sim: GraspSim, min_time: float) -> dict:
    rig, b = sim.rig, sim.batch
    pos, quat = sim.object_pose()
    rot = quat_to_mat(quat)
    lo = np.array([sim.objects[i].bound_lo for i in sim.active])
    hi = np.array([sim.objects[i].bound_hi for i in sim.active])
    roi = [
        rig.dirs_world[c][rig.roi_pixels(c, pos, rot, lo, hi)[0]] for c in range(len(rig.cameras))
    ]

    def bare_roi() -> None:
        for c, vec in enumerate(roi):
            b.ray(rig.origin[c], vec, geomgroup=EVERYTHING)

    def bare_full() -> None:
        for c in range(len(rig.cameras)):
            b.ray(rig.origin[c], rig.dirs_world[c], geomgroup=EVERYTHING)

    return {
        "roi_rays": int(sum(v.shape[1] for v in roi)),
        "full_rays": int(sum(len(d) for d in rig.dirs_world)),
        "cast_roi": timed(sim.cast, min_time),
        "bare_roi": timed(bare_roi, min_time),
        "cast_full": timed(lambda: sim.cast(roi=False), min_time),
        "bare_full": timed(bare_full, min_time),
    }


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) + f" ({os.cpu_count()} CPUs)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 8, 16])
    ap.add_argument("--min-time", type=float, default=1.0, help="seconds per measurement")
    args = ap.parse_args()
    if any(e < 1 for e in args.envs):
        ap.error("--envs: each count must be >= 1")
    if args.min_time <= 0:
        ap.error("--min-time must be positive")
    print(f"load average {load()} before; mujoco {mujoco.__version__}")
    phys, cams = {}, {}
    for e in args.envs:
        sim, _ = contact_scenes(e)
        touching = int((sim.contacts().links >= 1).sum())
        phys[e] = {
            **bench_physics(sim, args.min_time),
            "touching": touching,
            "nthread": sim.batch.nthread,
            "control_dt": sim.control_dt,
        }
        cams[e] = bench_cameras(sim, args.min_time)
        print(f"  E={e:<3d} done, load {load()}", flush=True)

    print("\nPhysics: one control step (20 substeps of 2 ms) of all E envs; hand in contact")
    print(
        f"{'E':>3s} {'touch':>5s} {'thr':>3s} {'env-steps/s':>11s} {'substeps/s':>10s} "
        f"{'sim-s/s':>8s} {'vs Batch':>8s} {'vs mj_step':>10s} {'Batch sim-s/s':>13s} "
        f"{'mj_step sim-s/s':>15s} {'same':>4s}"
    )
    for e, r in phys.items():
        rate = e / r["graspsim"]
        sims = rate * r["control_dt"]
        print(
            f"{e:3d} {r['touching']:>2d}/{e:<2d} {r['nthread']:3d} {rate:11.0f} "
            f"{rate * 20:10.0f} {sims:8.2f} {r['batch'] / r['graspsim']:8.2f} "
            f"{r['mj_step'] / r['graspsim']:10.2f} {e * r['control_dt'] / r['batch']:13.2f} "
            f"{e * r['control_dt'] / r['mj_step']:15.2f} "
            f"{'yes' if r['identical'] else 'NO':>4s}"
        )
    print("  vs X = X's time / GraspSim's time (1.0 = no overhead; mj_step is one thread)")

    print("\nCameras: both cameras, microseconds per env-step (rays per env in brackets)")
    print(
        f"{'E':>3s} {'cast ROI':>14s} {'bare ray':>9s} {'ratio':>6s} {'cast full':>16s} "
        f"{'bare ray':>9s} {'ratio':>6s} {'ROI/physics':>11s}"
    )
    for e, c in cams.items():
        us = {k: c[k] / e * 1e6 for k in ("cast_roi", "bare_roi", "cast_full", "bare_full")}
        phys_us = phys[e]["graspsim"] / e * 1e6
        print(
            f"{e:3d} {us['cast_roi']:7.0f} [{c['roi_rays']:4d}] {us['bare_roi']:9.0f} "
            f"{c['cast_roi'] / c['bare_roi']:6.2f} {us['cast_full']:7.0f} [{c['full_rays']:5d}] "
            f"{us['bare_full']:9.0f} {c['cast_full'] / c['bare_full']:6.2f} "
            f"{us['cast_roi'] / phys_us:11.2f}"
        )
    print("  ratio = GraspSim.cast time / bare Batch.ray time for the same rays")
    print(f"\nload average {load()} after")


if __name__ == "__main__":
    main()
