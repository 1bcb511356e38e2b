"""MuJoCo's rays against the cameras' hybrid caster (Embree object + MuJoCo hand), in one run.

Takes both cameras' ROI rays of E simulations (training objects in shallow-grasp starts, the
hand around the object) and casts them three ways: MuJoCo's `mj_ray` against everything the
cameras see (the baseline), MuJoCo against the hand and ground only, and `GraspSim`'s Embree
caster against the object's mesh (`ObjectRays`: what `GraspSim.cast` combines with the second).
Checks that the hybrid's first hits equal MuJoCo's and prints times, ratios and the load.

    python benchmarks/ray_backends.py [--envs 16] [--repeats 20]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from grasp_sim_node import key_states, objects
from grasp_sim_node.sim import RAY_GROUPS, GraspSim, quat_to_mat

EVERYTHING = np.array([1, 1, 0, 0, 0, 0], np.uint8)  # hand and ground (0), object visuals (1)


def timed(fn, repeats: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    if args.envs < 1 or args.repeats < 1:
        ap.error("--envs and --repeats must be >= 1")
    print(f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs) before")
    specs = [objects.load_object(n) for n in objects.TRAIN_OBJECTS]
    e_n = args.envs
    sim = GraspSim(specs, n_envs=e_n)
    for e in range(e_n):
        ks = key_states.shallow_grasp(np.random.default_rng(e), specs[e % len(specs)])
        key_states.reset_to(sim, e, e % len(specs), ks)
    rig = sim.rig
    pos, quat = sim.object_pose()
    rot = quat_to_mat(quat)
    lo = np.array([sim.objects[i].bound_lo for i in sim.active])
    hi = np.array([sim.objects[i].bound_hi for i in sim.active])
    parts = [rig.roi_pixels(c, pos, rot, lo, hi) for c in range(len(rig.cameras))]
    idx = np.concatenate([p[0] for p in parts], axis=1)  # (E, n) pixels, padded
    valid = np.concatenate([p[1] for p in parts], axis=1)
    cam = np.concatenate([np.full(p[0].shape, c) for c, p in enumerate(parts)], axis=1)
    ray = rig.first_ray[cam] + idx
    org, vec = rig.origins[cam], rig.dirs_all[ray]
    row = np.repeat(np.arange(e_n), idx.shape[1])
    obj = sim.active[row]

    def mujoco_all():
        return sim.batch.ray(org, vec, geomgroup=EVERYTHING)

    def mujoco_hand():
        return sim.batch.ray(org, vec, geomgroup=RAY_GROUPS)

    def embree():
        return sim._object_hits(pos, rot, row, cam.ravel(), ray.ravel(), obj).reshape(idx.shape)

    t_all, t_hg, t_em = (timed(f, args.repeats) for f in (mujoco_all, mujoco_hand, embree))
    d_all, g_all = mujoco_all()
    d_hg, g_hg = mujoco_hand()
    t_obj = embree()
    obj_hit = np.isfinite(t_obj) & ((g_hg < 0) | (t_obj < d_hg))
    hybrid_g = np.where(obj_hit, sim.obj_vis_geom[sim.active][:, None], g_hg)
    hybrid_d = np.where(obj_hit, t_obj, d_hg)
    same = (hybrid_g == g_all)[valid]
    both = valid & (g_all >= 0) & (hybrid_g == g_all)
    n_rays = int(valid.sum())
    print(f"{n_rays} ROI rays of both cameras ({e_n} envs; {idx.size} with padding):")
    print(f"  MuJoCo, everything      {t_all * 1e3:7.2f} ms  ({t_all / idx.size * 1e9:.0f} ns/ray)")
    print(f"  MuJoCo, hand + ground   {t_hg * 1e3:7.2f} ms")
    print(f"  Embree, object mesh     {t_em * 1e3:7.2f} ms")
    print(f"  hybrid / MuJoCo         {(t_hg + t_em) / t_all:7.2f}")
    print(
        f"  same first hit: {same.mean() * 100:.2f} % of rays; max depth difference "
        f"{np.abs(hybrid_d - d_all)[both].max():.2e} m"
    )
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
