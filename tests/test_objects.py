"""Objects: committed data loads, mass properties and frames are valid, MuJoCo rests them."""

from __future__ import annotations

import itertools
import json
import warnings

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from grasp_sim_node import objects
from grasp_sim_node.objects import MeshError

YCB = [n for n in objects.KNOWN_OBJECTS if n != "cube"]


@pytest.fixture(scope="module")
def specs():
    """All 18 known objects, which must come from the committed npz (no recomputation)."""
    mp = pytest.MonkeyPatch()
    mp.setattr(objects, "process_known", _no_compute)
    mp.setattr(objects, "process_mesh", _no_compute)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return {n: objects.load_object(n) for n in objects.KNOWN_OBJECTS}
    finally:
        mp.undo()


def _no_compute(*args, **kwargs):
    raise AssertionError("known objects must load from committed data")


@pytest.fixture(autouse=True)
def _tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASP_STACK_CACHE", str(tmp_path / "cache"))


def test_object_sets():
    assert objects.TRAIN_OBJECTS == (
        "cube",
        "005_tomato_soup_can",
        "006_mustard_bottle",
        "013_apple",
    )
    assert len(objects.TEST_OBJECTS) == 14 and not set(objects.TRAIN_OBJECTS) & set(
        objects.TEST_OBJECTS
    )
    manifest = json.loads((objects.DATA_DIR / "manifest.json").read_text())
    assert set(manifest["objects"]) == set(objects.KNOWN_OBJECTS)
    for name in YCB:
        assert (objects.DATA_DIR / f"{name}.npz").exists()
    size = sum(p.stat().st_size for p in objects.DATA_DIR.iterdir())
    assert size < 5e6


def test_cube(specs):
    cube = specs["cube"]
    assert cube.primitive == "box" and cube.box_half == (0.035,) * 3
    assert cube.mass == pytest.approx(0.1715)
    assert len(cube.visual_faces) == 12 and len(cube.convex_parts[0]) == 8
    assert np.allclose(cube.com, [0, 0, 0.035])


def test_masses_plausible(specs):
    for name, s in specs.items():
        assert 0.01 < s.mass < 2.0, name
        if name in objects.YCB_MASS_KG:
            assert s.mass == pytest.approx(objects.YCB_MASS_KG[name])
        density = s.mass / ConvexHull(s.visual_vertices).volume
        assert 20 < density < 3000, (name, density)


def test_inertia_valid(specs):
    for name, s in specs.items():
        assert np.allclose(s.inertia, s.inertia.T), name
        a, b, c = np.linalg.eigvalsh(s.inertia)
        assert a > 0 and a + b >= c, name
        # plausible size: radius of gyration below the bounding radius
        assert np.sqrt(c / s.mass) < s.radius, name


def test_body_frame(specs):
    for name, s in specs.items():
        assert abs(s.visual_vertices[:, 2].min()) < 1e-6, name
        assert np.allclose(s.com[:2], 0, atol=1e-6), name
        assert 0 < s.com[2] < s.height, name
        # the hulls' base is near the ground too: the visual mesh sinks < 2.5 mm at rest
        parts = np.concatenate(s.convex_parts)
        assert -1e-3 < parts[:, 2].min() < 2.5e-3, name


def test_parts_convex_and_small(specs):
    for name, s in specs.items():
        assert 1 <= len(s.convex_parts) <= 16, name
        for p in s.convex_parts:
            assert 4 <= len(p) <= 64, name
            assert len(ConvexHull(p).vertices) == len(p), name  # every vertex on the hull
        assert len(s.visual_faces) <= 20_000 and s.visual_faces.dtype == np.int32
        assert s.visual_faces.max() < len(s.visual_vertices)
    assert len(specs["025_mug"].convex_parts) > 1 and len(specs["065-h_cups"].convex_parts) > 1


def test_colours_distinct(specs):
    greys = [objects.HAND_GREY, objects.GROUND_GREY]
    cols = [np.array(s.rgba[:3]) for s in specs.values()]
    for a, b in itertools.combinations(cols, 2):
        assert np.linalg.norm(a - b) >= 0.15
    for c in cols:
        assert min(np.linalg.norm(c - np.array(g)) for g in greys) >= 0.15
    for name in ("my_part", "widget", "bracket"):
        user = np.array(objects.user_colour(name)[:3])
        assert objects.user_colour(name) == objects.user_colour(name)
        assert min(np.linalg.norm(user - c) for c in cols + [np.array(g) for g in greys]) >= 0.15


def test_round(specs):
    assert specs["056_tennis_ball"].round and specs["005_tomato_soup_can"].round
    assert not specs["cube"].round and not specs["025_mug"].round
    assert not specs["004_sugar_box"].round


def test_round_heuristic_matches_table(specs):
    """`rolls` (used for user meshes) agrees with the hand-made YCB table."""
    for name, s in specs.items():
        assert objects.rolls(np.concatenate(s.convex_parts)) == s.round, name


def test_large_mesh_is_decimated(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=5, radius=0.03)  # 20480 faces
    ball.export(tmp_path / "ball.stl")
    s = objects.load_mesh_file(tmp_path / "ball.stl")
    assert len(s.visual_faces) <= objects.MAX_VISUAL_FACES
    assert any("decimated" in n for n in s.notes)
    r = np.linalg.norm(s.visual_vertices - s.com, axis=1)
    assert np.abs(r - 0.03).max() < 0.5e-3  # still on the sphere


def _l_shape() -> trimesh.Trimesh:
    """An extruded L (6 x 6 cm, 3 cm thick): clearly not convex."""
    poly = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float) * 0.03
    n = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, 0.03)]])
    cap = [(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]
    faces = [(c, b, a) for a, b, c in cap] + [(a + n, b + n, c + n) for a, b, c in cap]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    mesh = trimesh.Trimesh(v, faces, process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def test_user_stl_and_obj(tmp_path):
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.08))
    box.export(tmp_path / "block.stl")
    s = objects.load_mesh_file(tmp_path / "block.stl", density=800)
    assert s.name == "block" and s.mass == pytest.approx(800 * 0.04 * 0.06 * 0.08)
    assert abs(s.visual_vertices[:, 2].min()) < 1e-9 and np.allclose(s.com, [0, 0, 0.04])
    assert len(s.convex_parts) == 1 and not s.round
    assert s.rgba == objects.user_colour("block")

    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    cyl.export(tmp_path / "tube.obj")
    s = objects.load_object(str(tmp_path / "tube.obj"))  # a path goes through load_object
    assert s.round and s.mass == pytest.approx(objects.DEFAULT_DENSITY * cyl.volume, rel=1e-4)
    s2 = objects.load_mesh_file(tmp_path / "tube.obj", name="t2", mass=0.2)  # from cache
    assert s2.mass == 0.2 and np.allclose(s2.inertia, s.inertia * 0.2 / s.mass)


def test_millimetre_file_warns(tmp_path):
    trimesh.creation.box(extents=(50, 50, 50)).export(tmp_path / "mm.stl")
    with pytest.warns(UserWarning, match="mm.stl.*metres"):
        objects.load_mesh_file(tmp_path / "mm.stl", mass=0.1)


def test_user_nonconvex_is_decomposed(tmp_path):
    _l_shape().export(tmp_path / "ell.stl")
    s = objects.load_mesh_file(tmp_path / "ell.stl", mass=0.1)
    assert len(s.convex_parts) >= 2
    assert all(len(p) <= 64 for p in s.convex_parts)


def test_folder(tmp_path):
    trimesh.creation.box(extents=(0.05,) * 3).export(tmp_path / "a.stl")
    trimesh.creation.icosphere(radius=0.03).export(tmp_path / "b.obj")
    (tmp_path / "notes.txt").write_text("ignored")
    (tmp_path / "masses.json").write_text(json.dumps({"a.stl": 0.3, "b": {"density": 1000}}))
    a, b = objects.load_folder(tmp_path)
    assert (a.name, b.name) == ("a", "b")
    assert a.mass == pytest.approx(0.3)
    assert b.mass == pytest.approx(1000 * trimesh.creation.icosphere(radius=0.03).volume)
    assert b.round and a.rgba != b.rgba


def test_bad_input(tmp_path):
    cases = {
        tmp_path / "missing.stl": None,
        tmp_path / "empty.stl": b"",
        tmp_path / "garbage.stl": b"this is not a mesh\n" * 20,
        tmp_path / "garbage.obj": bytes(range(256)) * 4,
        tmp_path / "flat.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n",
    }
    for path, content in cases.items():
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(MeshError, match=str(path)):
            objects.load_mesh_file(path)
    with pytest.raises(MeshError, match="empty_dir"):
        (tmp_path / "empty_dir").mkdir()
        objects.load_folder(tmp_path / "empty_dir")
    trimesh.creation.box(extents=(0.05,) * 3).export(tmp_path / "ok.stl")
    with pytest.raises(MeshError, match="ok.stl"):
        objects.load_mesh_file(tmp_path / "ok.stl", mass=-1.0)
    with pytest.raises(MeshError, match="ok.stl"):
        objects.load_mesh_file(tmp_path / "ok.stl", density=0.0)


def test_non_manifold_edge_is_repaired(tmp_path):
    box = trimesh.creation.box(extents=(0.05,) * 3)
    f0 = box.faces[0]
    faces = np.vstack([box.faces, [f0[::-1]], [f0]])  # a back-to-back sliver on face 0
    path = tmp_path / "sliver.stl"
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    with pytest.warns(UserWarning, match="sliver.stl.*non-manifold"):
        s = objects.load_mesh_file(path)
    assert any("non-manifold" in n for n in s.notes)
    assert s.mass == pytest.approx(objects.DEFAULT_DENSITY * 0.05**3)

    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)  # a missing side
    open_box.export(tmp_path / "open.obj")
    with pytest.warns(UserWarning, match="open.obj.*filled holes"):
        s = objects.load_mesh_file(tmp_path / "open.obj")
    assert s.mass == pytest.approx(objects.DEFAULT_DENSITY * 0.05**3)


def _scene(spec) -> str:
    asset, geoms = objects.mjcf_assets(spec, "obj")
    z0 = 0.0005 - min(0.0, np.concatenate(spec.convex_parts)[:, 2].min())
    return f"""
<mujoco>
  <option timestep="0.002" cone="elliptic" impratio="10"/>
  <asset>{asset}</asset>
  <worldbody>
    <geom type="plane" size="1 1 0.1" friction="0.8 0.005 0.0001"/>
    <body name="obj" pos="0 0 {z0}">
      <freejoint/>
      {objects.mjcf_inertial(spec)}
      {geoms}
    </body>
  </worldbody>
</mujoco>"""


@pytest.mark.parametrize("name", objects.KNOWN_OBJECTS)
def test_rests_in_mujoco(specs, name):
    spec = specs[name]
    model = mujoco.MjModel.from_xml_string(_scene(spec))
    body = model.body("obj").id
    assert model.body_mass[body] == pytest.approx(spec.mass)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if spec.primitive is None:  # MuJoCo re-centres meshes: the geoms must land where the spec is
        vis = model.geom("obj_vis")
        mesh = model.mesh(vis.dataid[0])
        local = model.mesh_vert[mesh.vertadr[0] : mesh.vertadr[0] + mesh.vertnum[0]]
        world = local @ data.geom_xmat[vis.id].reshape(3, 3).T + data.geom_xpos[vis.id]
        body_pts = world - data.xpos[body]
        assert np.allclose(body_pts.min(0), spec.visual_vertices.min(0), atol=1e-5)
        assert np.allclose(body_pts.max(0), spec.visual_vertices.max(0), atol=1e-5)
    start = data.xipos[body].copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    moved = np.linalg.norm(data.xipos[body] - start)  # the COM: a ball rolling shows here
    tilt = np.degrees(np.arccos(np.clip(data.xmat[body].reshape(3, 3)[2, 2], -1, 1)))
    assert moved < 5e-3, (name, moved)
    assert tilt < 5.0, (name, tilt)


# --- size augmentation: scaled variants ("<name>@<s>" / "<name>@<sx>x<sy>x<sz>") -----------------


def test_scaled_inertia_exact_on_an_irregular_mesh():
    """The det(S) S C S rule against trimesh's mass properties of the stretched mesh itself."""
    rng = np.random.default_rng(3)
    mesh = trimesh.convex.convex_hull(rng.normal(size=(40, 3)) * [0.03, 0.02, 0.05])
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(rng.uniform(size=3)))
    mesh.density = 700.0
    spec = objects.ObjectSpec(
        name="blob",
        mass=mesh.mass,
        com=mesh.center_mass,
        inertia=mesh.moment_inertia,
        visual_vertices=np.asarray(mesh.vertices),
        visual_faces=np.asarray(mesh.faces, np.int32),
        convex_parts=[np.asarray(mesh.vertices)],
        rgba=(1.0, 0.0, 0.0, 1.0),
    )
    assert abs(spec.inertia[0, 1]) > 1e-3 * spec.inertia[0, 0]  # a non-diagonal case
    s = np.array([1.3, 0.7, 2.1])
    out = objects.scale_object(spec, s)
    stretched = mesh.copy()
    stretched.apply_transform(np.diag([*s, 1.0]))
    stretched.density = 700.0
    assert out.mass == pytest.approx(stretched.mass, rel=1e-9)
    assert np.allclose(out.com, stretched.center_mass, atol=1e-12)
    assert np.allclose(out.inertia, stretched.moment_inertia, rtol=1e-9, atol=1e-15)


def test_scaled_names_load():
    cube = objects.load_object("cube")
    box = objects.load_object("cube@1.2x0.6x2.5")
    assert box.name == "cube@1.2x0.6x2.5" and objects.base_name(box.name) == "cube"
    ext = 2 * np.array(box.box_half)
    assert np.allclose(ext, [0.084, 0.042, 0.175])
    assert box.mass == pytest.approx(cube.mass * 1.8)
    analytic = (
        box.mass
        / 12
        * np.array(
            [ext[1] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[1] ** 2]
        )
    )
    assert np.allclose(np.diag(box.inertia), analytic)
    apple = objects.load_object("013_apple")
    small = objects.load_object("013_apple@0.85")
    assert small.round and small.rgba == apple.rgba
    assert small.mass == pytest.approx(apple.mass * 0.85**3)
    assert small.visual_vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)  # still rests on z=0
    assert objects.base_name("013_apple") == "013_apple"


@pytest.mark.parametrize("bad", ["cube@0", "cube@big", "cube@1x2", "cube@9", "nothing@1.2"])
def test_scaled_bad_names(bad):
    with pytest.raises(MeshError, match=bad.split("@")[0]):
        objects.load_object(bad)


@pytest.mark.parametrize("name", ["cube@1.2x1.2x2.8", "005_tomato_soup_can@1.3", "013_apple@0.85"])
def test_scaled_rest_in_mujoco(name):
    spec = objects.load_object(name)
    model = mujoco.MjModel.from_xml_string(_scene(spec))
    data = mujoco.MjData(model)
    body = model.body("obj").id
    mujoco.mj_forward(model, data)
    start = data.xipos[body].copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.xipos[body] - start) < 5e-3
