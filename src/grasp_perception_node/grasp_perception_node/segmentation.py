"""Colour segmentation of the object from the cameras' merged point clouds (paper III-C).

The paper segments the object "using the color": every object has its own flat colour, known
per object (`ObjectSpec.rgba`), and the simulator renders geoms unlit in that colour, so the
object's points carry it up to the float -> uint8 rounding. `COLOR_TOL` = 8 per channel keeps
that exact-ish match robust to rounding, mild shading or compression while staying far below
the spacing between the scene's colours (object colours should differ by > 2 * COLOR_TOL in
some channel from each other, the ground and the hand).

All functions are batched over E environments: clouds are padded (E, M, 3) arrays with a
boolean mask (E, M) of real points; the single-frame case is E = 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

COLOR_TOL = 8  # max |rgb - object rgb| per channel (uint8 units) for a point to be the object's


def rgb8(rgba: Sequence[float] | np.ndarray) -> np.ndarray:
    """uint8 (..., 3) colour from float rgb(a) in [0, 1] (e.g. `ObjectSpec.rgba`), as rendered."""
    c = np.asarray(rgba, dtype=float)[..., :3]
    return np.round(np.clip(c, 0.0, 1.0) * 255.0).astype(np.uint8)


def merge_clouds(
    clouds: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray | None]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate the cameras' clouds [(xyz (E, Mi, 3), rgb (E, Mi, 3), mask (E, Mi) | None)].

    The clouds must already be in the world frame. A missing mask means all points are real.
    Returns xyz (E, M, 3), rgb (E, M, 3), mask (E, M) with M = sum(Mi).
    """
    xyz = np.concatenate([np.asarray(c[0], dtype=float) for c in clouds], axis=1)
    rgb = np.concatenate([np.asarray(c[1], dtype=np.uint8) for c in clouds], axis=1)
    masks = [
        np.ones(np.shape(c[0])[:2], bool) if c[2] is None else np.asarray(c[2], bool)
        for c in clouds
    ]
    return xyz, rgb, np.concatenate(masks, axis=1)


def color_mask(
    rgb: np.ndarray,
    obj_rgb: np.ndarray,
    mask: np.ndarray | None = None,
    tol: int = COLOR_TOL,
) -> np.ndarray:
    """Boolean (E, M): real points whose every channel is within `tol` of the object colour.

    obj_rgb is (3,) for all environments or (E, 3), one colour per environment.
    """
    obj = np.asarray(obj_rgb, dtype=np.int16)
    obj = obj[None, None, :] if obj.ndim == 1 else obj[:, None, :]
    keep = (np.abs(rgb.astype(np.int16) - obj) <= tol).all(axis=-1)
    return keep if mask is None else keep & mask


def compact(
    xyz: np.ndarray, keep: np.ndarray, min_len: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move the kept points of each environment to the front, in their original order.

    Returns dense (E, K, 3), its mask (E, K) and counts (E,), where K = max(counts.max(),
    min_len): later stages work on K <= M columns only. Padding rows repeat the environment's
    last kept point (zeros if it kept none): finite and inside its cloud, but not real.
    """
    n_env, m = keep.shape
    counts = keep.sum(axis=1)
    k = max(int(counts.max(initial=0)), min_len)
    valid = np.arange(k) < counts[:, None]
    flat = np.flatnonzero(keep)  # grouped by environment, original order inside
    if flat.size == 0:
        return np.zeros((n_env, k, 3)), valid, counts
    # gather rather than scatter: slot j of env e takes its kept point min(j, counts - 1)
    starts = np.cumsum(counts) - counts
    slot = np.minimum(np.arange(k), np.maximum(counts - 1, 0)[:, None]) + starts[:, None]
    dense = np.take(np.reshape(xyz, (n_env * m, 3)), flat[np.minimum(slot, flat.size - 1)], 0)
    dense[counts == 0] = 0.0
    return dense, valid, counts


def segment(
    xyz: np.ndarray,
    rgb: np.ndarray,
    mask: np.ndarray | None,
    obj_rgb: np.ndarray,
    tol: int = COLOR_TOL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The object's dense cloud from a merged coloured cloud: `compact(xyz, color_mask(...))`."""
    return compact(xyz, color_mask(rgb, obj_rgb, mask, tol))
