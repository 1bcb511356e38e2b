"""The offline mesh pipeline: a mesh file -> the arrays of an `ObjectSpec`, and their storage.

`process_mesh`: read, repair (merge vertices, drop degenerate and duplicated faces, fill holes,
fix winding), move to the body frame, compute mass properties (uniform density, exact for a
watertight mesh, else from its convex hull), decimate the visual mesh if it has over
`MAX_VISUAL_FACES` faces (only if the surface stays within 0.5 mm), and build the collision
hulls. One convex hull is enough when the mesh fills at least `SINGLE_HULL_RATIO` (0.8) of the
hull's volume *and* the hull's sides (facets steeper than 60 degrees) stay within `MAX_SIDE_GAP`
(3.5 mm) of the surface over 95 % of their area: the hull then only hides lid recesses, rims and
dimples that closing fingers do not reach (cans, boxes, balls, fruit, wood block; the volume
ratio alone cannot tell a soup can, 0.89, from a bleach bottle, 0.91). Otherwise CoACD
decomposes it (mug, cups, bottles). Every hull keeps at most `MAX_HULL_VERTICES` vertices, as
MuJoCo's collision cost grows with them.

`save_npz` / `read_npz` store the result (`data/objects/<name>.npz` for the known objects,
written by `scripts/generate_object_data.py`; the user-mesh cache). The object catalogue
(`grasp_sim_node.objects`) is the public entry point; this module knows no object by name.
"""

from __future__ import annotations

import json
import os
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from grasp_msgs_py.services import MESH_SUFFIXES


class MeshError(ValueError):
    """A mesh file that is missing, empty, not a mesh, or cannot be repaired; names the file."""


MESH_KINDS = " or ".join(x.lstrip(".").upper() for x in MESH_SUFFIXES)  # "STL or OBJ"
PIPELINE_VERSION = 1  # bump when the processing changes: invalidates the user-mesh cache
MAX_VISUAL_FACES = 20_000  # above this the visual mesh is decimated (ray casts cost per face)
MAX_SURFACE_ERROR = 0.5e-3  # m: a decimated visual mesh must stay this close to the original
SINGLE_HULL_RATIO = 0.8  # one hull needs mesh volume / hull volume >= this ...
MAX_SIDE_GAP = 3.5e-3  # m: ... and the hull's sides this close to the surface (95th percentile)
MAX_HULL_VERTICES = 64
# CoACD's own hull decimation (decimate=True) shaves up to 5 mm off a bottle's base; its full
# hulls are reduced by `simplify_hull` instead, which keeps the extreme points.
COACD_PARAMS: dict = dict(
    threshold=0.05,
    max_convex_hull=16,
    preprocess_mode="auto",
    resolution=2000,
    mcts_nodes=20,
    mcts_iterations=150,
    mcts_max_depth=3,
    decimate=False,
    seed=0,
)
COACD_INPUT_FACES = 8_000  # the mesh handed to CoACD is decimated to about this many faces


def process_mesh(
    path: Path,
    density: float = 1.0,
    mass: float | None = None,
    warn: bool = True,
    base_fill: float = 0.0,
) -> dict:
    """Read, repair and decompose one mesh file into the arrays stored in an npz.

    `base_fill` > 0 adds a collision part filling the underside up to that height.

    Returns visual_vertices, visual_faces, parts (list of hull vertex arrays), mass, com,
    inertia, volume, notes (list of str) and `info` (a dict for the manifest).
    """
    t0 = time.time()
    path = Path(path)
    mesh = _read_mesh(path)
    source_faces = len(mesh.faces)
    mesh, notes = _repair(mesh, path)
    size = float(mesh.extents.max())
    if not 0.005 <= size <= 1.0:
        notes.append(f"largest extent {size:.4g} m: is the file really in metres?")
    hull = _hull(mesh, path)
    if mesh.is_watertight and mesh.volume > 0:
        props = mesh
    else:
        props = hull
        notes.append("not watertight after repair: mass properties from its convex hull")
    volume = float(props.volume)
    com = np.asarray(props.center_mass, dtype=np.float64)
    inertia_unit = np.asarray(props.moment_inertia, dtype=np.float64)  # density 1

    visual, note = _decimate(mesh)
    if note:
        notes.append(note)
    # an open mesh's volume means little: CoACD (its manifold preprocessing) decides
    ratio = volume / float(hull.volume) if props is mesh else 0.0
    gap = _side_gap(mesh, hull)
    if ratio >= SINGLE_HULL_RATIO and gap <= MAX_SIDE_GAP:
        parts, method = [hull.vertices], "convex hull"
    else:
        parts, method = _coacd(mesh), "coacd"
    parts = [simplify_hull(p) for p in parts if _solid(p)]
    if not parts:
        raise MeshError(f"{path}: no solid convex part, cannot repair")

    # level it on the collision hulls' nearest stable facet, then move to the body frame
    rot = resting_rotation(np.concatenate(parts), com)
    angle = np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))
    if angle > 1.0:
        notes.append(f"rotated {angle:.1f} deg to rest on a stable facet of its hull")
    verts = np.asarray(visual.vertices) @ rot.T
    shift = -np.array([*(rot @ com)[:2], verts[:, 2].min()])
    verts += shift
    parts = [p @ rot.T + shift for p in parts]
    com = rot @ com + shift
    if base_fill > 0:
        low = verts[verts[:, 2] < base_fill]
        parts.append(simplify_hull(np.vstack([low, low * [1.0, 1.0, 0.0]])))
        notes.append(
            f"underside filled up to {base_fill * 1e3:.0f} mm by one more hull "
            "(scan artefact; the visual mesh is unchanged)"
        )
    mass = float(mass) if mass is not None else density * volume
    inertia = _valid_inertia(rot @ inertia_unit @ rot.T * mass / volume, path)
    if warn:
        warn_repairs(path, notes)
    info = {
        "source_faces": source_faces,
        "visual_faces": len(visual.faces),
        "volume_m3": volume,
        "hull_volume_ratio": round(ratio, 4),
        "hull_side_gap_mm": round(gap * 1e3, 2),
        "collision": method,
        "parts": len(parts),
        "part_vertices": [len(p) for p in parts],
        "watertight": bool(mesh.is_watertight),
        "rest_rotation_deg": round(float(angle), 2),
        "seconds": round(time.time() - t0, 1),
    }
    return {
        "visual_vertices": verts,
        "visual_faces": np.asarray(visual.faces, dtype=np.int32),
        "parts": [np.asarray(p, dtype=np.float64) for p in parts],
        "mass": mass,
        "com": com,
        "inertia": inertia,
        "volume": volume,
        "notes": notes,
        "info": info,
    }


def simplify_hull(points: np.ndarray, max_vertices: int = MAX_HULL_VERTICES) -> np.ndarray:
    """At most `max_vertices` of a point set's hull vertices, chosen greedily.

    Starts from the six axis extremes (so the lowest point, which the object stands on, is
    kept) and repeatedly adds the point farthest outside the current hull: an inner
    approximation whose error is about the largest remaining bulge.
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    pts = pts[ConvexHull(pts).vertices]
    if len(pts) <= max_vertices:
        return pts
    chosen = list(dict.fromkeys(int(i) for i in np.r_[pts.argmin(0), pts.argmax(0)]))
    outside = np.arange(len(pts))  # the hull only grows: a point once inside stays inside
    while len(chosen) < max_vertices:
        try:
            eq = ConvexHull(pts[chosen]).equations  # n . x + d <= 0 inside
        except Exception:  # still flat: add the point farthest from the chosen ones
            d = np.min(np.linalg.norm(pts[:, None] - pts[chosen][None], axis=2), axis=1)
            chosen.append(int(d.argmax()))
            continue
        out = (pts[outside] @ eq[:, :3].T + eq[:, 3]).max(axis=1)
        if out.max() <= 1e-9:
            break
        chosen.append(int(outside[out.argmax()]))
        outside = outside[out > 1e-9]
    return pts[chosen]


def resting_rotation(points: np.ndarray, com: np.ndarray) -> np.ndarray:
    """The smallest rotation that sets the hull of `points` on its nearest stable facet.

    A facet is stable when the COM projects inside it; of those, the one whose outward normal
    points most nearly down is the one the object settles on when released as given. Without
    this a scanned ball, or a bottle whose scanned bottom is 1-2 degrees off, rolls or rocks.
    """
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    eq = hull.equations  # outward unit normal n and offset d: n . x + d = 0 on the facet
    for k in np.argsort(eq[:, 2]):
        n = eq[k, :3]
        foot = com - (n @ com + eq[k, 3]) * n
        same = np.all(np.abs(eq - eq[k]) < 1e-9, axis=1)  # qhull splits facets into triangles
        if any(_in_triangle(foot, points[hull.simplices[j]]) for j in np.flatnonzero(same)):
            return _rotation_between(n, np.array([0.0, 0.0, -1.0]))
    return np.eye(3)  # unreachable for a convex hull around its COM


def rolls(points: np.ndarray) -> bool:
    """Shape heuristic for `round`: some axis about which the outline is nearly a circle.

    For each principal axis of the points and each body axis, the outline of the points
    projected along it (its 2-D convex hull, sampled evenly along the boundary) must keep
    min/max radius about its centroid above 0.9: true for balls, fruit, cans and cups, false
    for boxes (0.71), hexagonal prisms (0.87), bottles with oval sections and mugs.
    """
    from scipy.spatial import ConvexHull

    x = np.asarray(points, dtype=np.float64)
    x = x - x.mean(axis=0)
    _, _, principal = np.linalg.svd(x, full_matrices=False)
    for axis in list(principal) + list(np.eye(3)):
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        p = x @ np.stack([u, np.cross(axis, u)]).T
        try:
            poly = p[ConvexHull(p).vertices]
        except Exception:  # degenerate outline
            continue
        edges = np.roll(poly, -1, axis=0) - poly
        lengths = np.linalg.norm(edges, axis=1)
        n = np.maximum(1, np.ceil(lengths / (lengths.sum() / 720)).astype(int))
        pts = np.concatenate(
            [a + np.outer(np.arange(k) / k, e) for a, e, k in zip(poly, edges, n, strict=True)]
        )
        r = np.linalg.norm(pts - _polygon_centroid(poly), axis=1)
        if r.min() / r.max() > 0.9:
            return True
    return False


def save_npz(path: Path, data: dict) -> None:
    """Compact storage: float32 vertices, int32 faces, float64 mass properties.

    Written to a temporary file and renamed, so a concurrent reader never sees half a file.
    """
    parts = data["parts"]
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            visual_vertices=np.asarray(data["visual_vertices"], dtype=np.float32),
            visual_faces=np.asarray(data["visual_faces"], dtype=np.int32),
            part_vertices=np.concatenate(parts).astype(np.float32),
            part_sizes=np.array([len(p) for p in parts], dtype=np.int32),
            mass=np.float64(data["mass"]),
            com=np.asarray(data["com"], dtype=np.float64),
            inertia=np.asarray(data["inertia"], dtype=np.float64),
            volume=np.float64(data["volume"]),
            notes=np.array(json.dumps(data["notes"])),
        )
    os.replace(tmp, path)


def read_npz(path: Path) -> dict | None:
    """The stored arrays, or None (with a warning) if the file is unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            sizes = z["part_sizes"]
            parts = np.split(z["part_vertices"].astype(np.float64), np.cumsum(sizes)[:-1])
            return {
                "visual_vertices": z["visual_vertices"],
                "visual_faces": z["visual_faces"],
                "parts": parts,
                "mass": float(z["mass"]),
                "com": z["com"],
                "inertia": z["inertia"],
                "volume": float(z["volume"]),
                "notes": json.loads(str(z["notes"])),
            }
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
        warnings.warn(f"{path} unreadable ({e}): recomputing", stacklevel=3)
        return None


def warn_repairs(path: Path, notes: list[str]) -> None:
    """Warn about repairs and fallbacks; levelling and decimation notes stay quiet."""
    for note in notes:
        if not note.startswith(("rotated", "visual mesh", "underside")):
            warnings.warn(f"{path}: {note}", stacklevel=3)


def check_mesh_file(path: Path) -> None:
    if not path.is_file():
        raise MeshError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: empty file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"{path}: not an {MESH_KINDS} file")


def _read_mesh(path: Path) -> trimesh.Trimesh:
    check_mesh_file(path)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types on garbage
        raise MeshError(f"{path}: not a readable mesh ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{path}: contains no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{path}: vertices are not finite")
    return mesh


def _repair(mesh: trimesh.Trimesh, path: Path) -> tuple[trimesh.Trimesh, list[str]]:
    """Merge vertices, drop degenerate and duplicated faces, fill holes, fix the winding.

    The YCB scans' few non-manifold edges are zero-area slivers plus back-to-back duplicate
    triangles on the same edge; removing both leaves a closed surface.
    """
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    mesh.merge_vertices()
    counts = np.bincount(mesh.edges_unique_inverse)
    nonmanifold = int((counts > 2).sum())
    done = []
    keep = mesh.nondegenerate_faces(height=1e-12)
    if (~keep).sum():
        done.append(f"removed {(~keep).sum()} degenerate faces")
    _, inverse, n = np.unique(
        np.sort(mesh.faces, axis=1), axis=0, return_inverse=True, return_counts=True
    )
    dup = (n[inverse.ravel()] > 1) & keep
    if dup.any():
        done.append(f"removed {dup.sum()} duplicated faces")
    mesh.update_faces(keep & ~dup)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < 4:
        raise MeshError(f"{path}: fewer than 4 usable triangles, cannot repair")
    if not mesh.is_watertight:
        before = len(mesh.faces)
        trimesh.repair.fill_holes(mesh)
        if len(mesh.faces) > before:
            done.append(f"filled holes with {len(mesh.faces) - before} faces")
    was_consistent = mesh.is_winding_consistent
    trimesh.repair.fix_normals(mesh, multibody=True)
    if not was_consistent:
        done.append("made the winding consistent")
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        done.append("inverted inside-out faces")
    notes = []
    if done or nonmanifold:
        what = f"{nonmanifold} non-manifold edges: " if nonmanifold else ""
        state = "now watertight" if mesh.is_watertight else "still not watertight"
        notes.append(f"repaired ({what}{', '.join(done) or 'nothing removed'}); {state}")
    return mesh, notes


def _hull(mesh: trimesh.Trimesh, path: Path) -> trimesh.Trimesh:
    try:
        hull = mesh.convex_hull
    except Exception as e:
        raise MeshError(f"{path}: flat or degenerate, no convex hull ({e})") from e
    if not hull.volume > 1e-12:
        raise MeshError(f"{path}: flat or degenerate (zero volume), cannot repair")
    return hull


def _decimate(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, str | None]:
    """The visual mesh: `mesh` itself, or a decimation that stays within MAX_SURFACE_ERROR.

    The error is checked both ways (original vertices and samples to the decimated surface and
    back) with open3d distance queries; the face target grows until it passes.
    """
    n = len(mesh.faces)
    if n <= MAX_VISUAL_FACES:
        return mesh, None
    import open3d as o3d

    src = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces)
    )
    probe = np.concatenate([mesh.vertices, mesh.sample(20_000, seed=0)])
    target = MAX_VISUAL_FACES
    while target < n:
        dec = src.simplify_quadric_decimation(target)
        v, f = np.asarray(dec.vertices), np.asarray(dec.triangles)
        err = max(
            _surface_distance(v, f, probe).max(),
            _surface_distance(mesh.vertices, mesh.faces, v).max(),
        )
        if err <= MAX_SURFACE_ERROR:
            out = trimesh.Trimesh(v, f, process=True)
            return out, (
                f"visual mesh decimated {n} -> {len(out.faces)} faces "
                f"(max surface error {err * 1e3:.2f} mm)"
            )
        target = int(target * 1.5)
    return mesh, f"visual mesh kept at {n} faces: decimation would exceed 0.5 mm"


def _side_gap(mesh: trimesh.Trimesh, hull: trimesh.Trimesh) -> float:
    """95th percentile distance from the hull's steep facets (|n_z| < 0.5) to the surface."""
    pts, face = trimesh.sample.sample_surface(hull, 20_000, seed=0)
    pts = pts[np.abs(hull.face_normals[face, 2]) < 0.5]
    if len(pts) == 0:
        return 0.0
    return float(np.percentile(_surface_distance(mesh.vertices, mesh.faces, pts), 95))


def _surface_distance(vertices, faces, points) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(faces, dtype=np.uint32)),
    )
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, dtype=np.float32))).numpy()


def _coacd(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """CoACD convex parts (vertex arrays) of a mesh pre-decimated to COACD_INPUT_FACES."""
    # open3d first: imported after coacd it fails with std::bad_cast
    import open3d as o3d  # noqa: I001
    import coacd

    coacd.set_log_level("error")
    v, f = mesh.vertices, mesh.faces
    if len(f) > COACD_INPUT_FACES:
        src = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f)
        )
        dec = src.simplify_quadric_decimation(COACD_INPUT_FACES)
        v, f = np.asarray(dec.vertices), np.asarray(dec.triangles)
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(v), np.asarray(f)), **COACD_PARAMS)
    return [np.asarray(pv, dtype=np.float64) for pv, _ in parts]


def _valid_inertia(inertia: np.ndarray, path: Path) -> np.ndarray:
    """Symmetric, positive definite, principal moments obeying the triangle inequality."""
    inertia = (inertia + inertia.T) / 2.0
    eig = np.linalg.eigvalsh(inertia)
    if not eig[0] > 0:
        raise MeshError(f"{path}: inertia not positive definite ({eig}), cannot repair")
    if eig[0] + eig[1] < eig[2] * (1 + 1e-6):  # a nearly flat object: pad the smallest
        inertia = inertia + np.eye(3) * (eig[2] * 1e-6 + eig[2] - eig[0] - eig[1])
    return inertia


def _in_triangle(p: np.ndarray, tri: np.ndarray, tol: float = 1e-12) -> bool:
    a, b, c = tri
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d20, d21 = v2 @ v0, v2 @ v1
    den = d00 * d11 - d01 * d01
    if den <= 0:
        return False
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return v >= -tol and w >= -tol and v + w <= 1 + tol


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix taking unit vector a to unit vector b (Rodrigues)."""
    v, c = np.cross(a, b), float(a @ b)
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def _solid(points: np.ndarray) -> bool:
    """A hull MuJoCo accepts: at least 1 mm^3 (CoACD can emit slivers)."""
    from scipy.spatial import ConvexHull

    try:
        return len(points) >= 4 and ConvexHull(points).volume > 1e-9
    except Exception:  # coplanar points
        return False


def _polygon_centroid(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-15:
        return poly.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
