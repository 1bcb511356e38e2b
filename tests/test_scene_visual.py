"""The hand's BH8-like visual geoms: inert (no contact, mass, sensor or ray change), so the
simulation and the camera clouds are bit-identical with and without them; renders show them."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_policy_node.baseline import BaselineController
from grasp_sim_node import objects, render, scene
from grasp_sim_node.sim import RAY_GROUPS, GraspSim

STATE = ("qpos", "qvel", "act", "sensordata", "actuator_force")


def _run(visual: bool, monkeypatch) -> dict:
    """40 control steps of the scripted baseline in 2 envs (apple, cube): every state array
    and every cast after each step, hit geoms by name (ids shift with the added geoms)."""
    monkeypatch.setattr(scene, "VISUAL", visual)
    sim = GraspSim([objects.load_object("013_apple"), objects.make_cube()], 2)
    sim.reset([0, 1], [0, 1], np.array([[0.3, 0.02], [0.28, -0.03]]), obj_yaw=[0.2, 0.5])
    ctl = BaselineController(2)
    out: dict[str, list] = {}
    for _ in range(40):
        for roi in (True, False):
            c = sim.cast(roi=roi)
            for f in ("xyz", "rgb", "mask", "depth", "camera", "pixel"):
                out.setdefault(f"{f}{roi}", []).append(getattr(c, f).copy())
            names = np.array(["" if g < 0 else sim.model.geom(int(g)).name for g in c.geom.ravel()])
            out.setdefault(f"geom{roi}", []).append(names)
        rot, pos = sim.palm_pose()
        cen = np.einsum("eij,ei->ej", rot, sim.object_com() - pos)  # in the palm frame
        dist = np.linalg.norm(cen, axis=1) - 0.06
        v, f = ctl.act(cen, np.ones(2, bool), dist, sim.finger_q())
        sim.set_command(v, f)
        sim.step()
        for f in STATE:
            out.setdefault(f, []).append(getattr(sim, f).copy())
    out["ngeom"] = [sim.model.ngeom]
    return out


def test_trajectory_and_clouds_bit_identical_with_and_without_visual_geoms(monkeypatch):
    plain = _run(False, monkeypatch)
    dressed = _run(True, monkeypatch)
    assert dressed["ngeom"][0] > plain["ngeom"][0] + 20  # the visual geoms are there
    for key in plain:
        if key == "ngeom":
            continue
        for k, (a, b) in enumerate(zip(plain[key], dressed[key], strict=True)):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (
                f"{key} differs at step {k}"
            )
    assert any(m.any() for m in plain["maskTrue"])  # the clouds saw the objects


def test_visual_geoms_are_inert():
    spec = objects.make_cube()
    import mujoco

    plain = mujoco.MjModel.from_xml_string(scene.scene_xml(spec, visual=False))
    vis = mujoco.MjModel.from_xml_string(scene.scene_xml(spec, visual=True))
    sel = vis.geom_group == scene.VISUAL_GROUP
    assert sel.sum() > 20
    assert (vis.geom_contype[sel] == 0).all() and (vis.geom_conaffinity[sel] == 0).all()
    assert RAY_GROUPS[scene.VISUAL_GROUP] == 0  # the cameras' MuJoCo rays skip the group
    for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_armature", "qpos0"):
        assert np.array_equal(getattr(plain, f), getattr(vis, f)), f
    names = lambda m, kind, n: [getattr(m, kind)(i).name for i in range(n)]  # noqa: E731
    assert names(plain, "sensor", plain.nsensor) == names(vis, "sensor", vis.nsensor)
    assert names(plain, "actuator", plain.nu) == names(vis, "actuator", vis.nu)
    assert (plain.nq, plain.nv, plain.na) == (vis.nq, vis.nv, vis.na)
    for g in scene.HAND_GEOMS:  # the collision geoms are unchanged
        a, b = plain.geom(g.name), vis.geom(g.name)
        for f in ("size", "pos", "quat", "type", "contype", "conaffinity", "friction", "rgba"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), (g.name, f)
    # the simulation's own models leave them out (speed)
    sim_model = scene.build_models([spec])[0]
    assert sim_model.ngeom == plain.ngeom


def test_figures_show_the_visual_hand(tmp_path):
    try:
        render.select_gl()
    except render.GLUnavailable as e:
        pytest.skip(f"no offscreen GL backend: {e}")
    from PIL import Image

    base = ["--view", "--width", "160", "--height", "120", "--x", "0.3", "--y", "0.0"]
    assert render.main(base + ["--out", str(tmp_path / "vis")]) == 0
    assert render.main(base + ["--out", str(tmp_path / "col"), "--collision"]) == 0
    a = np.asarray(Image.open(tmp_path / "vis" / "free_view.png").convert("RGB")).astype(int)
    b = np.asarray(Image.open(tmp_path / "col" / "free_view.png").convert("RGB")).astype(int)
    assert a.shape == b.shape == (120, 160, 3)
    assert a.std() > 5 and np.abs(a - b).mean() > 1.0  # another look of the same scene
