"""What the scene builder needs to know about one graspable object (produced by `objects`)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ObjectSpec:
    """A rigid object of uniform density, in its own body frame.

    The body frame's origin is the centre of the footprint at ground level when the object
    stands upright: the lowest vertex has z = 0, so placing the body at z = 0 (+ a hair) rests
    it on the ground. `com` and `inertia` are in that frame.
    """

    name: str
    mass: float  # kg
    com: np.ndarray  # (3,) centre of mass
    inertia: np.ndarray  # (3, 3) about the centre of mass, body axes
    visual_vertices: np.ndarray  # (V, 3) float64, the true surface the cameras see
    visual_faces: np.ndarray  # (F, 3) int32
    convex_parts: list[np.ndarray]  # each (v_i, 3): the collision hulls
    rgba: tuple[float, float, float, float]  # its own colour; segmentation relies on it
    round: bool = False  # rolls: gets condim 6 with rolling friction
    primitive: str | None = None  # "box" for the cube: half sizes in `box_half`
    box_half: tuple[float, float, float] | None = None
    source: str = ""  # where it came from (YCB id, user file path)
    notes: list[str] = field(default_factory=list)  # repairs and warnings made while loading

    @property
    def bound_center(self) -> np.ndarray:
        """Centre of the axis-aligned bounding box, body frame."""
        v = self.visual_vertices
        return (v.min(axis=0) + v.max(axis=0)) / 2.0

    @functools.cached_property
    def bound_lo(self) -> np.ndarray:
        """Body-frame bounding-box minimum corner of the surface."""
        return self.visual_vertices.min(axis=0)

    @functools.cached_property
    def bound_hi(self) -> np.ndarray:
        return self.visual_vertices.max(axis=0)

    @property
    def radius(self) -> float:
        """Radius of the bounding sphere about `bound_center`."""
        return float(np.max(np.linalg.norm(self.visual_vertices - self.bound_center, axis=1)))

    @property
    def height(self) -> float:
        return float(self.visual_vertices[:, 2].max())
