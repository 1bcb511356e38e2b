"""Two world-fixed pinhole depth cameras, done by ray casting.

Each pixel's ray has direction (u - cx)/fx, (v - cy)/fy, 1 in the camera's optical frame
(x right, y down, z forward, REP 103 optical convention), so MuJoCo's ray distance is the
depth directly. A camera may cast only the pixels inside the projection of the object's
bounding box (`roi`): every ray that can hit the object is inside it, so the object's
points are exactly those of the full frame (a test compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    name: str
    pos: tuple[float, float, float]  # world position of the optical centre
    lookat: tuple[float, float, float]
    # 128x96 sees ~250 points of a 7 cm cube (two cameras) for ~60% of 160x120's rays
    width: int = 128
    height: int = 96
    fovy_deg: float = 55.0

    @property
    def fy(self) -> float:
        return self.height / 2.0 / np.tan(np.radians(self.fovy_deg) / 2.0)

    @property
    def fx(self) -> float:
        return self.fy  # square pixels

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    def rotation(self) -> np.ndarray:
        """World-from-optical rotation (columns: optical x right, y down, z forward)."""
        z = np.asarray(self.lookat, float) - np.asarray(self.pos, float)
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return np.stack([x, y, z], axis=1)

    def pixel_dirs_optical(self) -> np.ndarray:
        """(H*W, 3) ray directions with z = 1 in the optical frame, row-major pixels."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        d = np.stack(
            [(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u, dtype=float)],
            axis=-1,
        )
        return d.reshape(-1, 3)


# Two cameras in front of the workspace, one to each side, looking down at its middle; the hand
# approaches from -x so they see the object's far side and top even while the hand wraps it.
DEFAULT_CAMERAS = (
    CameraSpec("camera_1", pos=(0.75, 0.45, 0.55), lookat=(0.25, 0.0, 0.03)),
    CameraSpec("camera_2", pos=(0.75, -0.45, 0.55), lookat=(0.25, 0.0, 0.03)),
)


class CameraRig:
    """Precomputed rays of a set of cameras and the pixels that can see a given box."""

    def __init__(self, cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS):
        self.cameras = cameras
        self.rot = [c.rotation() for c in cameras]
        self.origin = [np.asarray(c.pos, float) for c in cameras]
        self.dirs_opt = [c.pixel_dirs_optical() for c in cameras]
        self.dirs_world = [d @ r.T for d, r in zip(self.dirs_opt, self.rot, strict=True)]

    def project(self, cam: int, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) of world points (..., 3) and whether each is in front."""
        c = self.cameras[cam]
        p = (points - self.origin[cam]) @ self.rot[cam]  # optical frame
        z = p[..., 2]
        front = z > 1e-3
        zs = np.where(front, z, 1.0)
        uv = np.stack([c.fx * p[..., 0] / zs + c.cx, c.fy * p[..., 1] / zs + c.cy], axis=-1)
        return uv, front

    def roi_pixels(
        self, cam: int, center: np.ndarray, rot: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixels whose rays enter each environment's oriented box, padded: (idx, valid) (E, n).

        The box of environment e spans [lo[e], hi[e]] in a frame at center[e] rotated by
        rot[e] (world from box). Its corners' image rectangle gives the candidates; an exact
        ray-box (slab) test keeps those whose ray enters the box: every ray that can hit the
        object inside it. A box reaching behind the camera gets every pixel as a candidate.
        """
        c = self.cameras[cam]
        signs = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        local = np.where(signs[None] == 1, hi[:, None], lo[:, None])  # (E, 8, 3)
        corners = center[:, None] + np.einsum("eij,ekj->eki", rot, local)
        uv, front = self.project(cam, corners)
        ok = front.all(1)
        u0 = np.where(ok, np.floor(uv[..., 0].min(1)) - 1, 0).clip(0, c.width - 1).astype(int)
        u1 = np.where(ok, np.ceil(uv[..., 0].max(1)) + 1, c.width - 1).clip(0, c.width - 1)
        v0 = np.where(ok, np.floor(uv[..., 1].min(1)) - 1, 0).clip(0, c.height - 1).astype(int)
        v1 = np.where(ok, np.ceil(uv[..., 1].max(1)) + 1, c.height - 1).clip(0, c.height - 1)
        w = (u1.astype(int) - u0 + 1).max()
        h = (v1.astype(int) - v0 + 1).max()
        du, dv = np.meshgrid(np.arange(w), np.arange(h))
        u = u0[:, None] + du.ravel()[None]
        v = v0[:, None] + dv.ravel()[None]
        cand = (u <= u1[:, None]) & (v <= v1[:, None])
        pix = np.minimum(v, c.height - 1) * c.width + np.minimum(u, c.width - 1)
        d = np.einsum("eji,epj->epi", rot, self.dirs_world[cam][pix])  # box frame
        o = np.einsum("eji,ej->ei", rot, self.origin[cam][None] - center)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo[:, None] - o) / d
            t2 = (hi[:, None] - o) / d
        t_near = np.nan_to_num(np.fmin(t1, t2), nan=-np.inf).max(-1)
        t_far = np.nan_to_num(np.fmax(t1, t2), nan=np.inf).min(-1)
        hit = cand & (t_far >= np.maximum(t_near, 0.0))
        n = max(int(hit.sum(1).max()), 1)
        order = np.argsort(~hit, axis=1, kind="stable")[:, :n]  # hits first, in pixel order
        idx = np.take_along_axis(pix, order, axis=1)
        valid = np.take_along_axis(hit, order, axis=1)
        return idx, valid
