"""Nearest dense object point of every hand key point: d and V of the state (paper III-D, III-E).

`nearest_points` is brute force over all real points, batched: it minimises |b|^2 - 2 a.b
from (E, N, 4) x (E, 4, K) matmuls on coordinates centred on the key points (float64, so it
picks the true nearest point unless two are within ~1e-15 m^2), in blocks of environments that
stay in cache; d and V are then computed directly from the chosen point. Padding points never
win.
When an environment has no object point, d = D_MAX, V = 0 and the nearest point is the key
point itself, so the rewards built on them stay finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .keypoints import vectors_to_palm

D_MAX = 1.0  # m: d when no object point is seen (beyond any key point-object gap in reach)
_FAR = 1e30  # squared-norm stand-in for padding points
_BLOCK = 1 << 18  # (environment, key point, point) entries searched at once (2 MB)

__all__ = ["D_MAX", "Nearest", "nearest_points", "vectors_to_palm"]


@dataclass
class Nearest:
    """Per environment and key point, world frame."""

    points: np.ndarray  # (E, N, 3) nearest object point (the key point itself if none)
    d: np.ndarray  # (E, N) distance key point -> nearest point (D_MAX if none)
    v: np.ndarray  # (E, N, 3) unit vector key point -> nearest point (0 if none or d == 0)
    index: np.ndarray  # (E, N) column of the nearest point in the dense cloud (0 if none)


def nearest_points(
    kp: np.ndarray, xyz: np.ndarray, mask: np.ndarray, d_max: float = D_MAX
) -> Nearest:
    """Nearest real point of clouds (E, K, 3) with mask (E, K) to key points (E, N, 3)."""
    n_env, n_kp = kp.shape[:2]
    k = mask.shape[1]
    origin = kp.mean(axis=1, keepdims=True)  # centring keeps the dot expansion precise
    lhs = np.empty((n_env, n_kp, 4))  # (-2 a, 1) per key point
    np.multiply(kp - origin, -2.0, out=lhs[..., :3])
    lhs[..., 3] = 1.0
    rhs = np.empty((n_env, 4, k))  # (b, |b|^2) per point, coordinates along a contiguous axis
    rhs[:, :3] = np.swapaxes(xyz, 1, 2)
    rhs[:, :3] -= np.swapaxes(origin, 1, 2)
    b2 = rhs[:, :3] * rhs[:, :3]
    rhs[:, 3] = np.where(mask, b2[:, 0] + b2[:, 1] + b2[:, 2], _FAR)
    index = np.empty((n_env, n_kp), np.int64)
    step = max(1, _BLOCK // max(n_kp * k, 1))
    for s in range(0, n_env, step):  # blocks of environments keep (E, N, K) in cache
        index[s : s + step] = (lhs[s : s + step] @ rhs[s : s + step]).argmin(axis=-1)
    points = np.take_along_axis(xyz, index[..., None], axis=1)
    empty = ~mask.any(axis=1)
    points[empty] = kp[empty]
    index[empty] = 0
    diff = points - kp
    d = np.sqrt(np.einsum("enc,enc->en", diff, diff))
    v = diff / np.where(d > 0.0, d, 1.0)[..., None]
    d[empty] = d_max
    return Nearest(points=points, d=d, v=v, index=index)
