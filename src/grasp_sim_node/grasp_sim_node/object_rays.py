"""The cameras' rays against the objects' visual meshes, with Embree (open3d) in body frames.

MuJoCo's `mj_ray` costs about 2.5 us per ray against a YCB visual mesh whatever its face count,
against about 0.1 us for Embree's BVH (`benchmarks/ray_backends.py`), while it is fast for the
hand's boxes and capsules and the ground. So `GraspSim.cast` lets MuJoCo cast the hand and the
ground and this class the object: each ray goes into the object's body frame and meets the very
triangles MuJoCo compiled (its float32 mesh vertices placed by the geom's pose), so the first
hits are MuJoCo's own.
"""

from __future__ import annotations

import mujoco
import numpy as np
import open3d as o3d

_BOX_FACES = np.array(
    [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ],
    dtype=np.uint32,
)


def geom_triangles(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) in the geom's body frame and triangles (m, 3) of a mesh or box geom."""
    gtype = model.geom_type[geom]
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        va, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        fa, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        local = model.mesh_vert[va : va + nv].astype(float)
        faces = model.mesh_face[fa : fa + nf].astype(np.uint32)
    elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        local = signs * model.geom_size[geom]
        faces = _BOX_FACES
    else:
        raise ValueError(f"geom {geom}: object visuals must be meshes or boxes, not type {gtype}")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
    return model.geom_pos[geom] + local @ rot.reshape(3, 3).T, faces


class ObjectRays:
    """One Embree scene per object visual geom, in its body's frame."""

    def __init__(self, visuals: list[tuple[mujoco.MjModel, int]], nthreads: int = 0):
        """visuals: each object's (model, visual geom)."""
        self.nthreads = nthreads  # 0: all cores
        self.scenes = []
        for model, g in visuals:
            verts, faces = geom_triangles(model, g)
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(faces))
            self.scenes.append(scene)

    def cast(self, obj: np.ndarray, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Ray parameter t of the first hit (n,), inf for a miss: the hit is origin + t * dirs.

        obj (n,): object index of each ray; origin, dirs (n, 3): the ray in that object's body
        frame (dirs not necessarily unit).
        """
        t = np.full(len(obj), np.inf)
        if len(obj) == 0:
            return t
        rays = np.concatenate([origin, dirs], axis=1, dtype=np.float32)
        for i in np.flatnonzero(np.bincount(obj, minlength=len(self.scenes))):  # one call each
            sel = np.flatnonzero(obj == i)
            hit = self.scenes[i].cast_rays(o3d.core.Tensor(rays[sel]), nthreads=self.nthreads)
            t[sel] = hit["t_hit"].numpy()
        return t
