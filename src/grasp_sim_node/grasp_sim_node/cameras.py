"""Two world-fixed pinhole depth cameras, done by ray casting.

Each pixel's ray has direction (u - cx)/fx, (v - cy)/fy, 1 in the camera's optical frame
(x right, y down, z forward, REP 103 optical convention), so a ray's parameter at its hit is
the depth directly. A camera may cast only the pixels inside the projection of the object's
bounding box (`roi_rays`): every ray that can hit the object is inside it, so the object's
points are exactly those of the full frame (a test compares them).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    name: str
    pos: tuple[float, float, float]  # world position of the optical centre
    lookat: tuple[float, float, float]
    # 256x192 at the rig's distance: ~170 points of a 7 cm cube at a start (two cameras)
    width: int = 256
    height: int = 192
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
# Far enough out that the floor the wrist reaches (scene.WRIST_RANGE, x to 1.2 m) is in view:
# a pushed or sliding object is never lost behind them while the hand chases it.
DEFAULT_CAMERAS = (
    CameraSpec("camera_1", pos=(1.45, 0.9, 1.07), lookat=(0.45, 0.0, 0.03)),
    CameraSpec("camera_2", pos=(1.45, -0.9, 1.07), lookat=(0.45, 0.0, 0.03)),
)


def rig_record(cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS) -> list[dict]:
    """The rig as JSON-ready dicts: stored results name the scene they were measured in."""
    return [{**asdict(c), "pos": list(c.pos), "lookat": list(c.lookat)} for c in cameras]


class CameraRig:
    """Precomputed rays of a set of cameras and the pixels that can see a given box."""

    def __init__(self, cameras: tuple[CameraSpec, ...] = DEFAULT_CAMERAS):
        self.cameras = cameras
        self.rot = [c.rotation() for c in cameras]
        self.origin = [np.asarray(c.pos, float) for c in cameras]
        self.dirs_opt = [c.pixel_dirs_optical() for c in cameras]
        self.dirs_world = [d @ r.T for d, r in zip(self.dirs_opt, self.rot, strict=True)]
        # all cameras' rays in one table: camera c's pixel p is row first_ray[c] + p
        self.dirs_all = np.concatenate(self.dirs_world)
        self.dirs_all32 = self.dirs_all.astype(np.float32)
        self.first_ray = np.cumsum([0] + [len(d) for d in self.dirs_world])[:-1]
        self.origins = np.stack(self.origin)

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
        """`roi_rays` padded: pixel indices and which are real, (idx, valid) (E, n)."""
        env, pix = self.roi_rays(cam, center, rot, lo, hi)
        slot, n = row_slots(env, len(center))
        idx = np.zeros((len(center), n), dtype=np.int64)
        idx[env, slot] = pix
        valid = np.zeros((len(center), n), bool)
        valid[env, slot] = True
        return idx, valid

    def roi_rays(
        self, cam: int, center: np.ndarray, rot: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixels whose rays enter each environment's oriented box, flat: (env, pixel) (n,).

        The box of environment e spans [lo[e], hi[e]] in a frame at center[e] rotated by
        rot[e] (world from box): every ray that can hit the object inside it passes through
        it. A convex box in front of the camera projects to the convex hull of its corners'
        pixels, and a pixel row meets that hull in the chord between the extreme crossings of
        the box's 12 edges (the hull's sides are among them); the pixels of those chords (a
        hair wider, so float rounding can only add pixels) are returned env by env, each in
        row-major order. A box reaching behind the camera gets every pixel.
        """
        c = self.cameras[cam]
        local = np.where(_CORNER_SIGNS[None] == 1, hi[:, None], lo[:, None])  # (E, 8, 3)
        corners = center[:, None] + local @ np.swapaxes(rot, 1, 2)
        uv, front = self.project(cam, corners)
        ok = front.all(1)
        uv = np.where(ok[:, None, None], uv, 0.0)
        v0 = np.where(ok, np.floor(uv[..., 1].min(1) - _EPS), 0).clip(0, c.height - 1)
        v1 = np.where(ok, np.ceil(uv[..., 1].max(1) + _EPS), c.height - 1).clip(0, c.height - 1)
        h = int((v1 - v0).max()) + 1
        rows = v0[:, None] + np.arange(h)  # (E, h) candidate rows
        # each edge's crossing of each row: (E, 12, h)
        pa, pb = uv[:, _PAIR_A], uv[:, _PAIR_B]  # (E, 12, 2)
        va, vb = pa[..., 1:2], pb[..., 1:2]
        ua, ub = pa[..., 0:1], pb[..., 0:1]
        r = rows[:, None, :]
        dv = vb - va
        flat = np.abs(dv) < 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.clip((r - va) / np.where(flat, 1.0, dv), 0.0, 1.0)
        x = ua + s * (ub - ua)
        x_lo = np.where(flat, np.minimum(ua, ub), x)
        x_hi = np.where(flat, np.maximum(ua, ub), x)
        span = (r >= np.minimum(va, vb) - _EPS) & (r <= np.maximum(va, vb) + _EPS)
        u_lo = np.ceil(np.where(span, x_lo, np.inf).min(1) - _EPS)  # (E, h)
        u_hi = np.floor(np.where(span, x_hi, -np.inf).max(1) + _EPS)
        u_lo = np.where(ok[:, None], u_lo, 0.0)
        u_hi = np.where(ok[:, None], u_hi, c.width - 1.0)
        u_lo = np.maximum(u_lo, 0.0)
        u_hi = np.minimum(u_hi, c.width - 1.0)
        inside = (rows <= c.height - 1) & (u_hi >= u_lo)
        length = np.where(inside, u_hi - u_lo + 1, 0).astype(np.int64).ravel()
        # the chords' pixels, env by env, row by row (a ragged array laid out flat)
        seg = np.repeat(np.arange(length.size), length)
        first = np.cumsum(length) - length
        within = np.arange(len(seg)) - first[seg]
        pix = rows.ravel()[seg].astype(np.int64) * c.width + u_lo.ravel()[seg].astype(np.int64)
        return seg // h, pix + within


def row_slots(row: np.ndarray, n_rows: int) -> tuple[np.ndarray, int]:
    """Column of each entry of a flat, row-sorted ragged array once padded, and the width."""
    count = np.bincount(row, minlength=n_rows)
    slot = np.arange(len(row)) - (np.cumsum(count) - count)[row]
    return slot, max(int(count.max()) if n_rows else 0, 1)


_EPS = 1e-6  # pixels: the ROI's chords are widened by this, so rounding can only add pixels
_CORNER_SIGNS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
# the box's 12 edges (corners differing in one coordinate): a convex box projects to a convex
# polygon whose boundary is made of projected edges, so their extreme crossings of a pixel row
# bound the chord as those of all 28 corner-to-corner segments do
_PAIR_A, _PAIR_B = (
    np.array(v)
    for v in zip(*[(a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit], strict=True)
)
