"""`render_scene`: PNGs of the grasping scene, offscreen, for figures and debugging.

Kinds (each written to --out):
- `<camera>.png`: colour image from a depth camera's pose and intrinsics (`--camera camera_1`),
  rendered by MuJoCo as a free camera at the same pose (vertical fov = the camera's fovy);
- `free_view.png`: a free view (`--view`, placed by --azimuth/--elevation/--distance/--lookat);
- `<camera>_depth.png`: the ray-cast depth image (`GraspSim.depth_image`), colour-mapped,
  nearest black (NaN, nothing hit);
- `cloud_top.png`: a top view of both cameras' full-frame ray-cast cloud in the hit colours.
With none of --camera/--view/--depth/--cloud, all of them are written.

The scene: one object (`--object` name or mesh path) placed by `--seed` or --x/--y/--yaw, from
a normal or key initial state, optionally after `--steps` control steps of the scripted
baseline (`grasp_policy_node.baseline.BaselineController`, numpy only, fed from the ray-cast
object points directly on `GraspSim`: no perception node and no learning). Rendering is offscreen:
MUJOCO_GL=egl unless set, with OSMesa as the fallback when EGL cannot make a context.

Colour images show the scene as a figure should (`figure_model`): the BH8-like visual geoms
of `scene.scene_xml(visual=True)` with the hand's collision boxes hidden, shadows, a textured
ground; `--collision` draws the simulation's own model (its collision geometry) instead.

    render_scene --object 013_apple --seed 3 --steps 60 --out renders
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grasp_msgs_py import hand
from grasp_msgs_py.services import INITIAL_STATES, NORMAL
from grasp_sim_node.cameras import DEFAULT_CAMERAS, CameraRig, CameraSpec

if TYPE_CHECKING:  # mujoco is imported once the GL backend is chosen (`select_gl`)
    import mujoco

CAMERA_NAMES = tuple(c.name for c in DEFAULT_CAMERAS)
GL_BACKENDS = ("egl", "osmesa")
_PROBE = (
    "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
    "r = mujoco.Renderer(m, 8, 8); r.render(); r.close()"
)


class GLUnavailable(RuntimeError):
    """No offscreen OpenGL backend could make a context."""


_active_gl: str | None = None


def _probe(backend: str) -> str | None:
    """None if `backend` can render in a fresh process, else the reason it cannot."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60
        )
    except subprocess.TimeoutExpired:
        return "timed out creating a context"
    if r.returncode == 0:
        return None
    lines = [s for s in r.stderr.strip().splitlines() if s.strip()]
    return lines[-1] if lines else f"exit status {r.returncode}"


def _activate(backend: str) -> None:
    """Make `mujoco.Renderer` use `backend`, even if mujoco was imported with another one."""
    os.environ["MUJOCO_GL"] = backend
    from mujoco.rendering.classic import gl_context

    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        return  # glfw / glx: what mujoco picked at import
    gl_context.GLContext = GLContext


def select_gl() -> str:
    """Choose the GL backend once per process: $MUJOCO_GL if set, else EGL if a probe in a
    fresh process renders, else OSMesa. Raises GLUnavailable naming what was tried and why.

    PyOpenGL fixes its platform when first imported, so a failed backend cannot be swapped for
    another in the same process: hence the probe before committing to one.
    """
    global _active_gl
    if _active_gl is not None:
        return _active_gl
    backend = os.environ.get("MUJOCO_GL", "").lower()
    if not backend and "OpenGL" in sys.modules:  # the platform is already fixed
        backend = os.environ.get("PYOPENGL_PLATFORM", "egl").lower()
    if not backend:
        errors = {}
        for backend in GL_BACKENDS:
            err = _probe(backend)
            if err is None:
                break
            errors[backend] = err
        else:
            raise GLUnavailable(
                "no offscreen OpenGL backend works: "
                + "; ".join(f"MUJOCO_GL={b}: {e}" for b, e in errors.items())
                + " (EGL needs a GPU driver or Mesa's libEGL; OSMesa needs libosmesa6)"
            )
    try:
        _activate(backend)
    except ImportError as e:
        raise GLUnavailable(f"MUJOCO_GL={backend}: cannot load the backend ({e})") from e
    _active_gl = backend
    return backend


def make_renderer(
    model: mujoco.MjModel, width: int, height: int, shadows: bool = True
) -> mujoco.Renderer:
    """An offscreen renderer; shadows (of the lights that cast them) unless `shadows` is off."""
    backend = select_gl()
    import mujoco

    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    try:
        r = mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # the backend loaded but cannot make a context
        other = [b for b in GL_BACKENDS if b != backend]
        raise GLUnavailable(
            f"MUJOCO_GL={backend}: cannot create a GL context ({e}); "
            f"try MUJOCO_GL={' or '.join(other) or 'egl'}"
        ) from e
    r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    return r


class FigureScene:
    """The visual twin of one simulation: a model of the same object with the hand's visual
    geoms (`scene.scene_xml(visual=True)`) whose state is copied from the simulation (the
    same joints), the collision geoms of the hand hidden. Renders `env` of `sim` as it is."""

    def __init__(self, sim, env: int = 0):
        import mujoco

        self.sim, self.env = sim, env
        self.obj = int(sim.active[env])
        self.model = figure_model(sim.objects[self.obj])
        self.data = mujoco.MjData(self.model)
        src = sim.models[self.obj]
        if (self.model.nq, self.model.nv, self.model.na) != (src.nq, src.nv, src.na):
            raise RuntimeError("the figure model's joints differ from the simulation's")

    def sync(self) -> mujoco.MjData:
        """Copy the simulation's state (positions, velocities, activations) and run forward."""
        import mujoco

        d = self.sim.get_data(self.env)
        self.data.qpos[:] = d.qpos
        self.data.qvel[:] = d.qvel
        if self.model.na:
            self.data.act[:] = d.act
        mujoco.mj_forward(self.model, self.data)
        return self.data


def figure_model(spec) -> mujoco.MjModel:
    """The scene of object `spec` with the BH8-like visual geoms, the hand's collision geoms
    made invisible (alpha 0), for figures."""
    import mujoco

    from grasp_sim_node import scene

    m = mujoco.MjModel.from_xml_string(scene.scene_xml(spec, visual=True))
    for g in scene.HAND_GEOMS:
        m.geom_rgba[m.geom(g.name).id, 3] = 0.0
    return m


def camera_to_free(spec: CameraSpec) -> mujoco.MjvCamera:
    """A free MuJoCo camera with a depth camera's pose (both have no roll: x is horizontal)."""
    pos, lookat = np.asarray(spec.pos, float), np.asarray(spec.lookat, float)
    return free_camera(*_az_el_dist(lookat - pos), lookat)


def _az_el_dist(forward: np.ndarray) -> tuple[float, float, float]:
    dist = float(np.linalg.norm(forward))
    f = forward / dist
    return float(np.degrees(np.arctan2(f[1], f[0]))), float(np.degrees(np.arcsin(f[2]))), dist


def free_camera(azimuth: float, elevation: float, distance: float, lookat) -> mujoco.MjvCamera:
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    cam.lookat[:] = lookat
    return cam


def render_rgb(
    renderer: mujoco.Renderer, data: mujoco.MjData, cam: mujoco.MjvCamera, fovy: float
) -> np.ndarray:
    """(H, W, 3) uint8 image; a free camera's vertical field of view is the model's fovy."""
    renderer.model.vis.global_.fovy = fovy
    renderer.update_scene(data, camera=cam)
    return renderer.render().copy()


def colour_depth(depth: np.ndarray, cmap: str = "turbo") -> np.ndarray:
    """Depth (H, W) metres -> (H, W, 3) uint8, near to far over the hit range, NaN black."""
    from matplotlib import colormaps

    ok = np.isfinite(depth)
    out = np.zeros(depth.shape + (3,), np.uint8)
    if ok.any():
        lo, hi = float(depth[ok].min()), float(depth[ok].max())
        t = (depth[ok] - lo) / max(hi - lo, 1e-9)
        out[ok] = np.round(colormaps[cmap](t)[:, :3] * 255).astype(np.uint8)
    return out


def depth_at_size(sim, env: int, cam: int, width: int, height: int) -> np.ndarray:
    """`GraspSim.depth_image` of camera `cam` with its intrinsics at width x height pixels."""
    rig = sim.rig
    spec = dataclasses.replace(rig.cameras[cam], width=width, height=height)
    sim.rig = CameraRig(tuple(spec if i == cam else c for i, c in enumerate(rig.cameras)))
    try:
        return sim.depth_image(env, cam)
    finally:
        sim.rig = rig


def cloud_figure(xyz: np.ndarray, rgb: np.ndarray, width: int, height: int, path: Path) -> None:
    """Top view (x right, y up) of points (N, 3) in their colours (N, 3) uint8, highest on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dpi = 100
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    ax = fig.add_axes((0.12, 0.1, 0.85, 0.85))
    order = np.argsort(xyz[:, 2])
    ax.scatter(xyz[order, 0], xyz[order, 1], c=rgb[order] / 255.0, s=2.0, marker=".", linewidths=0)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(-0.15, 0.65)
    ax.set_ylim(-0.4, 0.4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("ray-cast cloud, top view", fontsize=9)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def save_png(path: Path, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(image)).save(path)


# ----------------------------------------------------------------------------- the scene
def object_points(sim, env: int = 0) -> np.ndarray:
    """World points (n, 3) of the active object seen by the cameras (ROI cast, true geom ids)."""
    c = sim.cast(env_ids=[env])
    body = sim.model.geom_bodyid[np.maximum(c.geom[0], 0)]
    return c.xyz[0][c.mask[0] & (body == sim.obj_body[sim.active[env]])]


def baseline_step(sim, ctl) -> bool:
    """One control step of the scripted baseline on env 0 of `sim`, fed from the cameras'
    true object points (the state's centroid and min d, without the perception package).
    Returns False when the step ends an episode (self-collision or hand on the ground)."""
    pts = object_points(sim)
    seen = len(pts) > 0
    rot, pos = sim.palm_pose()
    q = sim.finger_q()
    centroid = (pts.mean(0) - pos[0]) @ rot[0] if seen else np.zeros(3)
    kp, _ = hand.keypoints_world(q[0], sim.wrist_q()[0])
    dist = np.linalg.norm(kp[:, None] - pts[None], axis=-1).min() if seen else np.inf
    v, f = ctl.act(centroid[None], np.array([seen]), np.array([dist]), q)
    sim.set_command(v, f)
    sim.step()
    c = sim.contacts()
    return not (c.self_collision[0] or c.ground[0])


def build_scene(args: argparse.Namespace):
    """A one-environment `GraspSim` in the requested start, after `args.steps` baseline steps."""
    from grasp_policy_node.baseline import BaselineController
    from grasp_sim_node import key_states
    from grasp_sim_node import objects as objmod
    from grasp_sim_node.placement import sample_placement
    from grasp_sim_node.sim import GraspSim

    spec = objmod.load_object(args.object)
    sim = GraspSim([spec], 1)
    rng = np.random.default_rng(args.seed)
    if args.start != NORMAL:
        key_states.reset_to(sim, 0, 0, key_states.KEY_STARTS[args.start](rng, spec))
    else:
        if args.x is not None:
            xy, yaw = np.array([args.x, args.y]), args.yaw
        else:
            p = sample_placement(rng, spec)
            xy, yaw = p.xy, p.yaw
        sim.reset([0], [0], xy[None], obj_yaw=[yaw])
    ctl = BaselineController(1)
    for k in range(args.steps):
        if not baseline_step(sim, ctl):
            print(f"render_scene: episode ended after {k + 1} steps", file=sys.stderr)
            break
    return sim


def render_all(args: argparse.Namespace) -> list[Path]:
    """Write the requested PNGs; returns their paths."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sim = build_scene(args)
    w, h = args.width, args.height
    nothing = not (args.camera or args.view or args.depth or args.cloud)
    cams = args.camera or (list(CAMERA_NAMES) if nothing else [])
    depth_cams = (args.camera or list(CAMERA_NAMES)) if (args.depth or nothing) else []
    view = args.view or nothing
    written: list[Path] = []
    if cams or view:
        import mujoco

        if args.collision:  # the simulation's own model: env 0's, with its object
            model, data = sim.batch.get_model(0), sim.get_data(0)
            mujoco.mj_forward(model, data)
        else:
            fig = FigureScene(sim, 0)
            model, data = fig.model, fig.sync()
        renderer = make_renderer(model, w, h, shadows=not args.collision)
        try:
            for name in cams:
                spec = sim.rig.cameras[CAMERA_NAMES.index(name)]
                img = render_rgb(renderer, data, camera_to_free(spec), spec.fovy_deg)
                written.append(out / f"{name}.png")
                save_png(written[-1], img)
            if view:
                lookat = args.lookat
                if lookat is None:  # between the palm and the object
                    palm = sim.palm_pose()[1][0]
                    lookat = (palm + sim.object_com()[0]) / 2.0
                cam = free_camera(args.azimuth, args.elevation, args.distance, lookat)
                img = render_rgb(renderer, data, cam, args.fovy)
                written.append(out / "free_view.png")
                save_png(written[-1], img)
        finally:
            renderer.close()
    for name in depth_cams:
        depth = depth_at_size(sim, 0, CAMERA_NAMES.index(name), w, h)
        written.append(out / f"{name}_depth.png")
        save_png(written[-1], colour_depth(depth))
    if args.cloud or nothing:
        c = sim.cast(roi=False)
        m = c.mask[0]
        written.append(out / "cloud_top.png")
        cloud_figure(c.xyz[0][m], c.rgb[0][m], w, h, written[-1])
    return written


# ----------------------------------------------------------------------------- CLI
def _positive(name: str):
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        if not 16 <= v <= 4096:
            raise argparse.ArgumentTypeError(f"{name} must be in 16..4096, got {v}")
        return v

    return parse


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="render_scene",
        description=__doc__.split("\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--camera",
        action="append",
        choices=CAMERA_NAMES,
        help="colour image from this depth camera's pose (repeatable)",
    )
    ap.add_argument("--view", action="store_true", help="a free view (see --azimuth ...)")
    ap.add_argument(
        "--depth", action="store_true", help="ray-cast depth image of each --camera (all if none)"
    )
    ap.add_argument("--cloud", action="store_true", help="top view of the ray-cast cloud")
    ap.add_argument(
        "--collision",
        action="store_true",
        help="draw the simulation's collision geometry (default: the BH8-like visual hand)",
    )
    ap.add_argument("--azimuth", type=float, default=135.0, help="free view, degrees")
    ap.add_argument("--elevation", type=float, default=-35.0, help="free view, degrees")
    ap.add_argument("--distance", type=float, default=0.8, help="free view, metres")
    ap.add_argument(
        "--lookat",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="free view target (default: between palm and object)",
    )
    ap.add_argument("--fovy", type=float, default=45.0, help="free view field of view, degrees")
    ap.add_argument("--object", default="cube", help="object name or mesh path")
    ap.add_argument("--seed", type=int, default=0, help="placement and key-state seed")
    ap.add_argument("--x", type=float, help="object x (m), with --y (normal start)")
    ap.add_argument("--y", type=float, help="object y (m), with --x")
    ap.add_argument("--yaw", type=float, default=0.0, help="object yaw (rad), with --x/--y")
    ap.add_argument("--start", choices=INITIAL_STATES, default=NORMAL, help="initial state")
    ap.add_argument("--steps", type=int, default=0, help="scripted-baseline steps first")
    ap.add_argument("--out", default="renders", help="output folder")
    ap.add_argument("--width", type=_positive("--width"), default=640, help="pixels")
    ap.add_argument("--height", type=_positive("--height"), default=480, help="pixels")
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if (args.x is None) != (args.y is None):
        ap.error("--x and --y go together")
    if args.x is not None and args.start != NORMAL:
        ap.error(f"--x/--y/--yaw place a normal start; --start {args.start} places the object")
    if args.steps < 0:
        ap.error(f"--steps must be >= 0, got {args.steps}")
    if args.distance <= 0:
        ap.error(f"--distance must be positive, got {args.distance}")
    if not 1.0 <= args.fovy <= 170.0:
        ap.error(f"--fovy must be in 1..170 degrees, got {args.fovy}")
    from grasp_sim_node.objects import MeshError

    try:
        paths = render_all(args)
    except MeshError as e:
        ap.error(f"--object: {e}")
    except GLUnavailable as e:
        print(f"render_scene: {e}", file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
