"""MJCF emission of one object: its mesh assets, geoms and inertial element (`scene` builds the
rest of the model around them)."""

from __future__ import annotations

import numpy as np

from grasp_sim_node.object_spec import ObjectSpec


def mjcf_assets(spec: ObjectSpec, prefix: str) -> tuple[str, str]:
    """(asset_xml, geom_xml) for one object body; pair it with `mjcf_inertial(spec)`.

    Collision geoms go to group 3, the visual mesh (what the cameras ray-cast) to group 1 with
    contype/conaffinity 0 and mass 0. Round objects get condim 6 (rolling friction).
    """
    rgba = _fmt(spec.rgba)
    condim = "6" if spec.round else "4"
    coll = f'group="3" rgba="{rgba}" friction="0.8 0.005 0.0001" condim="{condim}"'
    vis = f'group="1" contype="0" conaffinity="0" mass="0" rgba="{rgba}"'
    if spec.primitive == "box":
        half = _fmt(spec.box_half)
        pos = f'pos="0 0 {spec.box_half[2]:.9g}"'
        geoms = (
            f'<geom name="{prefix}_col0" type="box" size="{half}" {pos} {coll}/>\n'
            f'<geom name="{prefix}_vis" type="box" size="{half}" {pos} {vis}/>'
        )
        return "", geoms
    assets, geoms = [], []
    for k, part in enumerate(spec.convex_parts):
        assets.append(f'<mesh name="{prefix}_col{k}" vertex="{_fmt(part.ravel())}"/>')
        geoms.append(f'<geom name="{prefix}_col{k}" type="mesh" mesh="{prefix}_col{k}" {coll}/>')
    assets.append(
        f'<mesh name="{prefix}_vis" inertia="shell" vertex="{_fmt(spec.visual_vertices.ravel())}"'
        f' face="{" ".join(map(str, spec.visual_faces.ravel()))}"/>'
    )
    geoms.append(f'<geom name="{prefix}_vis" type="mesh" mesh="{prefix}_vis" {vis}/>')
    return "\n".join(assets), "\n".join(geoms)


def mjcf_inertial(spec: ObjectSpec) -> str:
    """The body's explicit `<inertial>` element (full inertia about the COM, body axes)."""
    i = spec.inertia
    full = (i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2])
    return f'<inertial pos="{_fmt(spec.com)}" mass="{spec.mass:.9g}" fullinertia="{_fmt(full)}"/>'


def _fmt(values) -> str:
    return " ".join(f"{float(v):.7g}" for v in np.ravel(values))
