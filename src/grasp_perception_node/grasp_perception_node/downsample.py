"""Down-sampling of the object's dense cloud to exactly N_POINTS = 32 points P (paper III-D).

The paper reduces the cloud to 32 points "using the voxel downsampling method". A voxel grid
alone cannot hit an exact count, so, per environment and deterministically:

1. voxel-downsample exactly as open3d's `voxel_down_sample` does (mean of the points in each
   voxel; voxel index floor((p - (min_bound - s/2)) / s)), starting from the size
   s0 = sqrt(1.4 A / 48), A = half the cloud's bounding-box surface (a surface cloud occupies
   about area / s^2 voxels; 1.4 measured on boxes seen by two cameras, 48 inside the accepted
   band VOXEL_BAND = [32, 64] voxels);
2. while outside the band, secant steps s <- s * sqrt(n / 48) (clipped to [1/4, 4], at most
   MAX_ITERS voxelisations, only for the unsettled clouds; most settle at s0), keeping the
   try with the fewest voxels >= 32;
3. farthest-point-sample those voxel centroids down to 32, starting from the one nearest their
   centroid.

Clouds of <= 32 points, and clouds that never reached 32 voxels (e.g. all points equal), use
their raw points in step 3 instead; candidate sets wider than FPS_MAX_CANDIDATES (rare) are
strided down to it first, which bounds the FPS memory. With fewer than 32 candidates the rest
of P repeats the first (nearest-to-centroid) pick; `n_valid` counts the real ones (0 for an
empty cloud, whose P is all zeros). All of it is batched over E environments without Python
loops over them, and each cloud's result is independent of the batch it is in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_msgs_py import obs_layout

N_POINTS = obs_layout.N_POINTS
VOXEL_BAND = (N_POINTS, 2 * N_POINTS)  # accepted occupied-voxel counts before the final FPS
SIZE_MIN = 1e-3  # m: the search never goes finer (keeps grids small; finer = raw points anyway)
_TARGET = 48.0  # voxels aimed at: a little above the band's geometric middle (45), so that few
# clouds fall short of 32 at the first size and need another voxelisation
MAX_ITERS = 4
# Voxels a cloud occupies ~ seen area / s^2; two cameras' clouds of boxes occupy as many as
# 1.4 times half their bounding box surface would (measured), so s0 starts there.
_SEEN_AREA = 1.4
_BITMAP_CELLS = 1 << 16  # grids up to max(this, 8 * points) cells use bincount, larger ones sort
FPS_MAX_CANDIDATES = 2 * VOXEL_BAND[1]  # wider candidate sets are strided down first (memory)


def masked_bounds(xyz: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-environment min and max corners (E, 3) of the real points (zeros when there are none)."""
    return _bounds(_soa(xyz), mask)


def _soa(xyz: np.ndarray) -> np.ndarray:
    """(E, K, 3) -> contiguous (E, 3, K): reductions and element-wise passes over points run
    several times faster along a contiguous last axis than over (K, 3) rows."""
    return np.ascontiguousarray(np.swapaxes(xyz, 1, 2))


def _bounds(xt: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = mask[:, None, :]
    lo = xt.min(axis=2, where=m, initial=np.inf)
    hi = xt.max(axis=2, where=m, initial=-np.inf)
    empty = ~mask.any(axis=1)
    lo[empty] = 0.0
    hi[empty] = 0.0
    return lo, hi


def _voxel_keys(
    xt: np.ndarray, mask: np.ndarray, lo: np.ndarray, hi: np.ndarray, size: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global voxel key (E, K) of every point (padding -> offsets[-1]) and offsets (E + 1,).

    Environment e owns keys offsets[e] .. offsets[e + 1] - 1: its grid's cells in x-major order.
    Voxel indices are open3d's: floor((p - (min_bound - s / 2)) / s).
    """
    min_bound = lo - 0.5 * size[:, None]  # open3d: GetMinBound() - voxel_size * 0.5
    dims = np.floor((hi - min_bound) / size[:, None]) + 1.0
    cells = dims[:, 0] * dims[:, 1] * dims[:, 2]
    if cells.sum() > 2.0**52:
        raise ValueError("voxel size too small for the cloud's extent")
    offsets = np.zeros(len(size) + 1)
    np.cumsum(cells, out=offsets[1:])
    idx = xt - min_bound[:, :, None]
    idx /= size[:, None, None]
    np.floor(idx, out=idx)
    # integer-valued float arithmetic is exact below 2**53; one cast at the end
    keys = (idx[:, 0] * dims[:, 1, None] + idx[:, 1]) * dims[:, 2, None] + idx[:, 2]
    keys += offsets[:-1, None]
    keys = np.where(mask, keys, offsets[-1]).astype(np.int64)
    return keys, offsets.astype(np.int64)


def _voxelize(
    xt: np.ndarray,
    mask: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    size: np.ndarray,
    means: bool,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Occupied voxels of SoA clouds xt (E, 3, K): environment of each (U,), their centroids
    (3, U) (None unless `means`) and the count per environment (E,). Voxels come sorted by key."""
    keys, offsets = _voxel_keys(xt, mask, lo, hi, size)
    total = int(offsets[-1])
    cent = None
    if _use_bitmap(total, keys.size):  # small grids: dense bincount, no sort
        flat = keys.ravel()
        cnt = np.bincount(flat, minlength=total + 1)[:total]
        occ = np.flatnonzero(cnt)
        if means:  # one bincount over (voxel, axis) bins; sums in point order, as open3d's
            bins = (keys[:, None, :] * 3 + np.arange(3)[:, None]).ravel()
            sums = np.bincount(bins, xt.ravel(), 3 * (total + 1)).reshape(total + 1, 3)
            cent = sums[occ].T / cnt[occ]
    else:
        occ, inv = np.unique(keys[mask], return_inverse=True)
        if means:
            cnt = np.bincount(inv, minlength=occ.size)
            cent = np.stack([np.bincount(inv, xt[:, c][mask], occ.size) for c in range(3)])
            cent /= cnt
    env = np.searchsorted(offsets, occ, side="right") - 1
    return env, cent, np.bincount(env, minlength=len(size))


def _use_bitmap(cells: int, n_points: int) -> bool:
    """Both voxel paths give identical results; this picks the cheaper one."""
    return cells <= max(_BITMAP_CELLS, 8 * n_points)


def _as_sizes(size: float | np.ndarray, n_env: int) -> np.ndarray:
    s = np.broadcast_to(np.asarray(size, dtype=float), (n_env,))
    if np.any(s <= 0.0):
        raise ValueError("voxel size must be > 0")
    return s


def voxel_counts(xyz: np.ndarray, mask: np.ndarray, size: float | np.ndarray) -> np.ndarray:
    """Number of occupied voxels (E,) of each cloud (E, K, 3) for voxel size(s) (scalar or (E,))."""
    xt = _soa(xyz)
    lo, hi = _bounds(xt, mask)
    return _voxelize(xt, mask, lo, hi, _as_sizes(size, len(xt)), means=False)[2]


def voxel_down_sample(
    xyz: np.ndarray, mask: np.ndarray, size: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched equivalent of open3d's `voxel_down_sample` (same points, sorted by voxel index).

    Clouds (E, K, 3) with mask (E, K); size scalar or (E,). Returns centroids (E, C, 3)
    (padding zero), their mask (E, C) and counts (E,).
    """
    xt = _soa(xyz)
    lo, hi = _bounds(xt, mask)
    env, cent, n = _voxelize(xt, mask, lo, hi, _as_sizes(size, len(xt)), means=True)
    out, cmask = _scatter(env, cent, n)
    return np.swapaxes(out, 1, 2), cmask, n


def _scatter(env: np.ndarray, values: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns (3, U) grouped by sorted environment -> padded SoA (E, 3, C) and mask (E, C)."""
    width = max(int(n.max(initial=0)), 1)
    pos = np.arange(env.size) - (np.cumsum(n) - n)[env]
    out = np.zeros((len(n), 3, width))
    for c in range(3):  # the three coordinates
        out[:, c][env, pos] = values[c]
    return out, np.arange(width) < n[:, None]


def open3d_voxel_down_sample(xyz: np.ndarray, size: float) -> np.ndarray:
    """open3d's own `voxel_down_sample` of one cloud (N, 3) -> (U, 3); the tests' reference."""
    import open3d as o3d  # lazy: heavy, and only the tests need it

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, dtype=float)))
    return np.asarray(cloud.voxel_down_sample(float(size)).points)


def initial_voxel_size(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """First voxel size guess (E,) from the clouds' bounding boxes lo, hi (E, 3)."""
    e = np.sort(hi - lo, axis=1)
    half_area = e[:, 0] * e[:, 1] + e[:, 1] * e[:, 2] + e[:, 0] * e[:, 2]
    return np.maximum(np.sqrt(_SEEN_AREA * half_area / _TARGET), SIZE_MIN)


def _rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return a if idx.size == len(a) else a[idx]  # no copy when every environment is selected


def _cap(pts: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Packed SoA candidates (R, 3, C) -> at most FPS_MAX_CANDIDATES evenly strided per row.

    The stride depends on the row's own count only, so results do not depend on the batch.
    """
    if pts.shape[2] <= FPS_MAX_CANDIDATES:
        return pts, mask
    cnt = mask.sum(axis=1)
    stride = np.maximum(cnt / FPS_MAX_CANDIDATES, 1.0)
    cols = (np.arange(FPS_MAX_CANDIDATES) * stride[:, None]).astype(np.int64)
    cols = np.minimum(cols, np.maximum(cnt - 1, 0)[:, None])
    keep = np.arange(FPS_MAX_CANDIDATES) < cnt[:, None]
    return np.take_along_axis(pts, cols[:, None, :], axis=2), keep


def farthest_point_sample(
    xyz: np.ndarray, mask: np.ndarray, n: int = N_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """Indices (E, n) of a farthest-point sample of each cloud (E, C, 3), and min(N_e, n).

    Starts from the point nearest the cloud's centroid (ties: lowest index); entries past the
    real count repeat that first pick (index 0 for an empty cloud).
    """
    return _fps(_soa(xyz), mask, n)


def _fps(xt: np.ndarray, mask: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    n_env, _, width = xt.shape
    cnt = mask.sum(axis=1)
    centroid = (xt * mask[:, None, :]).sum(axis=2) / np.maximum(cnt, 1)[:, None]
    diff = xt - centroid[:, :, None]
    first = np.where(mask, np.einsum("eck,eck->ek", diff, diff), np.inf).argmin(axis=1)
    # all pairwise squared distances once, in float32 (only their order matters; element-wise,
    # so exact and independent of the batch), then each greedy step is a row gather, a
    # minimum and an argmax over (E, C)
    x32 = xt.astype(np.float32)
    d = x32[:, :, :, None] - x32[:, :, None, :]
    d *= d
    pair = (d[:, 0] + d[:, 1] + d[:, 2]).reshape(n_env * width, width)
    base = np.arange(n_env) * width
    min_d = np.where(mask, np.float32(np.inf), np.float32(-np.inf))
    out = np.empty((n, n_env), np.int64)
    cur = first
    for i in range(n):  # the 32 greedy picks
        out[i] = cur
        if i + 1 < n:
            np.minimum(min_d, np.take(pair, base + cur, axis=0), out=min_d)
            cur = min_d.argmax(axis=1)
    n_real = np.minimum(cnt, n)
    return np.where(np.arange(n)[:, None] < n_real, out, first).T, n_real


@dataclass
class Downsampled:
    """P in the world frame and how it was made, per environment."""

    points: np.ndarray  # (E, N_POINTS, 3); all zeros where n_valid == 0
    n_valid: np.ndarray  # (E,) real points in `points` (the rest repeat points[:, 0])
    voxel_size: np.ndarray  # (E,) voxel size used, nan where raw points were sampled
    n_voxels: np.ndarray  # (E,) voxels at that size (0 where raw points were sampled)


def downsample(xyz: np.ndarray, mask: np.ndarray, n_points: int = N_POINTS) -> Downsampled:
    """Exactly `n_points` points per cloud (E, K, 3) with mask (E, K), see the module doc."""
    counts = mask.sum(axis=1)
    if not np.array_equal(mask, np.arange(mask.shape[1]) < counts[:, None]):
        from .segmentation import compact  # the raw-point path needs points packed in front

        xyz, mask, counts = compact(xyz, mask)
    xt = _soa(xyz)
    lo, hi = _bounds(xt, mask)
    n_env = len(xt)
    size = initial_voxel_size(lo, hi)
    best_size = np.full(n_env, np.nan)
    best_n = np.zeros(n_env, np.int64)
    best_try = np.full(n_env, -1)
    tries = []  # (rows, SoA centroids (R, 3, C), mask (R, C)) of each try
    active = np.flatnonzero(counts > n_points)
    for i in range(MAX_ITERS):  # secant steps on the voxel size, only for unsettled clouds
        if active.size == 0:
            break
        s = size[active]
        env, cent, n = _voxelize(
            _rows(xt, active), _rows(mask, active), lo[active], hi[active], s, means=True
        )
        tries.append((active, *_scatter(env, cent, n)))
        better = (n >= VOXEL_BAND[0]) & ((best_n[active] == 0) | (n < best_n[active]))
        best_size[active[better]] = s[better]
        best_n[active[better]] = n[better]
        best_try[active[better]] = i
        done = (n >= VOXEL_BAND[0]) & (n <= VOXEL_BAND[1])
        done |= (n < VOXEL_BAND[0]) & (s <= SIZE_MIN)
        size[active] = np.maximum(s * np.clip(np.sqrt(n / _TARGET), 0.25, 4.0), SIZE_MIN)
        active = active[~done]
    raw = np.flatnonzero((best_try < 0) & (counts > 0))
    width_raw = int(counts[raw].max(initial=0))
    groups = [
        (rows[best_try[rows] == i], *_cap(pts[best_try[rows] == i], m[best_try[rows] == i]))
        for i, (rows, pts, m) in enumerate(tries)
    ]
    if width_raw:
        groups.append((raw, *_cap(xt[raw, :, :width_raw], mask[raw, :width_raw])))
    width = max([g[1].shape[2] for g in groups], default=1)
    cand = np.zeros((n_env, 3, width))
    cmask = np.zeros((n_env, width), bool)
    for rows, pts, m in groups:  # one group per try plus the raw one, not per environment
        cand[rows, :, : pts.shape[2]] = pts
        cmask[rows, : m.shape[1]] = m
    idx, n_valid = _fps(cand, cmask, n_points)
    points = np.take_along_axis(cand, idx[:, None, :], axis=2).transpose(0, 2, 1)
    points[n_valid == 0] = 0.0
    return Downsampled(points=points, n_valid=n_valid, voxel_size=best_size, n_voxels=best_n)
