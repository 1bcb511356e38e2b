"""render_scene: one PNG of each kind, non-blank and of the requested size; bad arguments."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from grasp_sim_node import render

W, H = 96, 72


def _check_png(path, width=W, height=H) -> None:
    assert path.exists(), path
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape == (height, width, 3), path
    assert img.reshape(-1, 3).std(0).max() > 5.0, f"{path.name} is blank"


def _gl_or_skip() -> None:
    try:
        render.select_gl()
    except render.GLUnavailable as e:
        pytest.skip(f"no offscreen GL backend: {e}")


def test_depth_and_cloud(tmp_path):
    """Ray-cast kinds need no GL."""
    args = ["--depth", "--cloud", "--out", str(tmp_path), "--width", str(W), "--height", str(H)]
    assert render.main(args + ["--x", "0.25", "--y", "0.05", "--yaw", "0.3"]) == 0
    for name in ("camera_1_depth.png", "camera_2_depth.png", "cloud_top.png"):
        _check_png(tmp_path / name)


def test_camera_and_free_view(tmp_path):
    _gl_or_skip()
    args = [
        "--camera",
        "camera_1",
        "--view",
        "--out",
        str(tmp_path),
        "--width",
        str(W),
        "--height",
        str(H),
        "--start",
        "close_fingers",
        "--steps",
        "2",
    ]
    assert render.main(args) == 0
    for name in ("camera_1.png", "free_view.png"):
        _check_png(tmp_path / name)
    assert not (tmp_path / "camera_2.png").exists()


def test_camera_matches_depth_image(tmp_path):
    """The rendered camera and the ray-cast depth image see the object at the same pixels."""
    _gl_or_skip()
    args = [
        "--camera",
        "camera_2",
        "--depth",
        "--out",
        str(tmp_path),
        "--width",
        "256",
        "--height",
        "192",
        "--x",
        "0.3",
        "--y",
        "0.0",
    ]
    assert render.main(args) == 0
    rgb = np.asarray(Image.open(tmp_path / "camera_2.png").convert("RGB")).astype(int)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)  # the red cube
    assert red.sum() > 50
    sim = render.build_scene(render.parser().parse_args(["--x", "0.3", "--y", "0.0"]))
    depth = render.depth_at_size(sim, 0, 1, 256, 192)
    rows, cols = np.nonzero(red)
    z_cube = depth[rows, cols]
    z_ground = np.nanmedian(depth[rows.min() - 10 : rows.min() - 2, cols.min() : cols.max()])
    assert np.nanmedian(z_cube) < z_ground  # the cube stands in front of the ground behind it


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--camera", "camera_9"], "--camera"),
        (["--width", "5"], "--width"),
        (["--x", "0.3"], "--x"),
        (["--start", "shallow_grasp", "--x", "0.3", "--y", "0"], "--x"),
        (["--object", "no_such_thing.stl"], "--object"),
    ],
)
def test_bad_arguments(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        render.main(argv + ["--out", str(tmp_path)])
    assert e.value.code == 2
    assert needle in capsys.readouterr().err
