"""MuJoCo rays against open3d's Embree scene for the cameras' rays, in one run.

Casts one camera's ROI rays of E simulations (training objects in shallow-grasp starts) three
ways: MuJoCo against everything the camera sees, MuJoCo against the hand and ground only, and
Embree against the object's surface mesh alone (the part a hybrid caster would hand over), and
checks that the hybrid's first hits equal MuJoCo's. Prints times, ratios and the load average.

    python benchmarks/ray_backends.py [--envs 16] [--repeats 20]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import open3d as o3d

from grasp_sim_node import key_states, objects
from grasp_sim_node.sim import RAY_GROUPS, GraspSim, quat_to_mat

HAND_GROUND = np.array([1, 0, 0, 0, 0, 0], np.uint8)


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
    print(f"load average {os.getloadavg()[0]:.2f} (2 CPUs) before")
    specs = [objects.load_object(n) for n in objects.TRAIN_OBJECTS]
    e_n = args.envs
    sim = GraspSim(specs, n_envs=e_n)
    for e in range(e_n):
        ks = key_states.shallow_grasp(np.random.default_rng(e), specs[e % len(specs)])
        key_states.reset_to(sim, e, e % len(specs), ks)
    cl = sim.cast()
    n = int((cl.camera[0] == 0).sum())
    vec = np.ascontiguousarray(sim.rig.dirs_world[0][cl.pixel[:, :n]])  # (E, n, 3)
    org = sim.rig.origin[0]
    pos, quat = sim.object_pose()
    rot = quat_to_mat(quat)
    scenes = []
    for s in specs:
        sc = o3d.t.geometry.RaycastingScene()
        sc.add_triangles(o3d.core.Tensor(s.visual_vertices.astype(np.float32)),
                         o3d.core.Tensor(s.visual_faces.astype(np.uint32)))  # fmt: skip
        scenes.append(sc)
    o_obj = np.einsum("eji,ej->ei", rot, org[None] - pos)
    d_obj = np.einsum("eji,enj->eni", rot, vec)
    rays = np.concatenate([np.broadcast_to(o_obj[:, None], d_obj.shape), d_obj], -1)
    groups = [(o, np.flatnonzero(sim.active == o)) for o in np.unique(sim.active)]
    tensors = [(o, rows, o3d.core.Tensor(rays[rows].reshape(-1, 6).astype(np.float32)))
               for o, rows in groups]  # fmt: skip

    def embree():
        t = np.full((e_n, n), np.inf)
        for o, rows, tensor in tensors:
            t[rows] = scenes[o].cast_rays(tensor, nthreads=2)["t_hit"].numpy().reshape(-1, n)
        return t

    t_all = timed(lambda: sim.batch.ray(org, vec, geomgroup=RAY_GROUPS), args.repeats)
    t_hg = timed(lambda: sim.batch.ray(org, vec, geomgroup=HAND_GROUND), args.repeats)
    t_em = timed(embree, args.repeats)
    d_all, g_all = sim.batch.ray(org, vec, geomgroup=RAY_GROUPS)
    d_hg, g_hg = sim.batch.ray(org, vec, geomgroup=HAND_GROUND)
    t_obj = embree()
    obj_hit = np.isfinite(t_obj) & ((g_hg < 0) | (t_obj < d_hg))
    hybrid_d = np.where(obj_hit, t_obj, d_hg)
    m = sim.model
    vis = np.array([np.flatnonzero((m.geom_bodyid == b) & (m.geom_group == 1))[0]
                    for b in sim.obj_body[sim.active]])  # fmt: skip
    same = np.where(obj_hit, vis[:, None], g_hg) == g_all
    print(f"{e_n * n} rays ({e_n} envs x {n}):")
    per_ray = t_all / (e_n * n) * 1e9
    print(f"  MuJoCo, everything      {t_all * 1e3:7.2f} ms  ({per_ray:.0f} ns/ray)")
    print(f"  MuJoCo, hand + ground   {t_hg * 1e3:7.2f} ms")
    print(f"  Embree, object mesh     {t_em * 1e3:7.2f} ms")
    print(f"  hybrid / MuJoCo         {(t_hg + t_em) / t_all:7.2f}")
    print(f"  same first hit: {same.mean() * 100:.2f} % of rays; max depth difference "
          f"{np.abs(np.where(g_all >= 0, hybrid_d - d_all, 0)).max():.2e} m")  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
