"""Synthetic depth noise of the paper's Eq. 7: p_noisy = p + |eps| * u.

u is a uniformly random unit vector (a normalised standard Gaussian 3-vector) and eps a scalar
~ N(0, sigma), drawn independently per point and per frame, so the displacement is isotropic
with a half-normal length: mean |eps| = sigma * sqrt(2 / pi). The paper's sigma is 1 cm, which
covers the depth error of common cameras (RealSense D435: 0.5-1 cm at 1 m). It is applied to
the raw merged cloud before segmentation, so it moves geometry only; colours are untouched.
"""

from __future__ import annotations

import numpy as np

DEFAULT_SIGMA = 0.01  # m, paper section IV-F


def add_noise(xyz: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Noisy copy of points (..., 3); sigma <= 0 returns `xyz` itself and draws nothing.

    Draws, in this order, eps (...,) then u (..., 3) from `rng`, for every entry including
    padded ones, so the stream depends only on the array shape (reproducible with a seed).
    """
    if sigma <= 0.0:
        return xyz
    eps = rng.normal(0.0, sigma, size=xyz.shape[:-1])
    u = rng.standard_normal(xyz.shape)
    norm = np.sqrt(np.einsum("...i,...i->...", u, u))
    scale = np.abs(eps) / np.maximum(norm, 1e-300)  # norm = 0 has probability zero
    return xyz + u * scale[..., None]
