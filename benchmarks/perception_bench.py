"""Per-stage cost of the batched perception core, in microseconds per environment.

Scene per environment: a box of 4-8 cm side resting on the ground in front of the palm, seen
by two cameras of 1,000 points each (75 % on the box faces facing the camera, 20 % ground,
5 % hand), the fingers half closed. Run:

    PYTHONPATH=src/grasp_msgs_py:src/grasp_perception_node python benchmarks/perception_bench.py
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from grasp_msgs_py import hand
from grasp_perception_node import distances, downsample, keypoints, noise, segmentation
from grasp_perception_node.observation import Perception

OBJ_RGB = np.array([200, 40, 40], np.uint8)
GROUND_RGB = np.array([128, 128, 128], np.uint8)
HAND_RGB = np.array([60, 60, 60], np.uint8)


def box_scene(
    n_env: int, per_camera: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Merged clouds xyz (E, 2 * per_camera, 3), rgb, finger joints q (E, 8), wrist (E, 4)."""
    half = rng.uniform(0.02, 0.04, (n_env, 1, 3))
    centre = np.stack(
        [rng.uniform(0.06, 0.2, n_env), rng.uniform(-0.1, 0.1, n_env), half[:, 0, 2]], -1
    )
    yaw = rng.uniform(-np.pi, np.pi, n_env)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((n_env, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    cams = np.array([[0.6, 0.5, 0.6], [0.6, -0.5, 0.6]])
    xyz, rgb = [], []
    for cam in cams:  # two cameras, not environments
        n_obj, n_gnd = int(0.75 * per_camera), int(0.2 * per_camera)
        n_hand = per_camera - n_obj - n_gnd
        # box faces (not the bottom) facing the camera: oversample, keep the visible ones
        face = rng.integers(0, 5, (n_env, 4 * n_obj))
        local = rng.uniform(-1.0, 1.0, (n_env, 4 * n_obj, 3))
        axis, sign = np.array([0, 0, 1, 1, 2])[face], np.array([-1, 1, -1, 1, 1])[face]
        np.put_along_axis(local, axis[..., None], sign[..., None].astype(float), axis=-1)
        normal = np.zeros_like(local)
        np.put_along_axis(normal, axis[..., None], sign[..., None].astype(float), axis=-1)
        pts = np.einsum("eij,ekj->eki", rot, local * half) + centre[:, None]
        nrm = np.einsum("eij,ekj->eki", rot, normal)
        seen = np.einsum("ekc,ekc->ek", nrm, cam - pts) > 0.0
        order = np.argsort(~seen, axis=1, kind="stable")[:, :n_obj]
        obj = np.take_along_axis(pts, order[..., None], axis=1)
        gnd = np.concatenate(
            [
                rng.uniform(-0.1, 0.4, (n_env, n_gnd, 1)),
                rng.uniform(-0.3, 0.3, (n_env, n_gnd, 1)),
                np.zeros((n_env, n_gnd, 1)),
            ],
            -1,
        )
        hnd = rng.normal([0.0, 0.0, hand.PALM_HEIGHT], 0.03, (n_env, n_hand, 3))
        xyz.append(np.concatenate([obj, gnd, hnd], axis=1))
        rgb.append(
            np.concatenate(
                [
                    np.broadcast_to(OBJ_RGB, (n_env, n_obj, 3)),
                    np.broadcast_to(GROUND_RGB, (n_env, n_gnd, 3)),
                    np.broadcast_to(HAND_RGB, (n_env, n_hand, 3)),
                ],
                axis=1,
            )
        )
    q = np.tile([0.3, 0.8, 0.27, 0.3, 0.8, 0.27, 0.8, 0.27], (n_env, 1))
    wrist = np.zeros((n_env, 4))
    wrist[:, 3] = rng.uniform(-0.5, 0.5, n_env)
    return np.concatenate(xyz, 1), np.concatenate(rgb, 1), q, wrist


def timed(fn: Callable[[], object], min_time: float = 0.3) -> float:
    """Best-of-3 mean seconds per call, each run lasting about `min_time`."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_time / 3:
            break
        n *= 2
    best = dt / n
    for _ in range(2):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def bench(n_env: int, per_camera: int, min_time: float) -> dict[str, float]:
    rng = np.random.default_rng(0)
    xyz, rgb, q, wrist = box_scene(n_env, per_camera, rng)
    mask = np.ones(xyz.shape[:2], bool)
    tau = np.zeros((n_env, 4))
    noisy = noise.add_noise(xyz, noise.DEFAULT_SIGMA, rng)
    dense, dmask, _ = segmentation.segment(xyz, rgb, mask, OBJ_RGB)
    kp, _ = hand.keypoints_world(q, wrist)
    s0 = downsample.initial_voxel_size(*downsample.masked_bounds(dense, dmask))
    vox, vmask, _ = downsample.voxel_down_sample(dense, dmask, s0)
    perc = Perception(n_env, OBJ_RGB)
    perc_noisy = Perception(n_env, OBJ_RGB, noise_sigma=0.01, rng=np.random.default_rng(1))
    stages: dict[str, Callable[[], object]] = {
        "noise (Eq. 7, all points)": lambda: noise.add_noise(xyz, 0.01, rng),
        "segmentation": lambda: segmentation.segment(noisy, rgb, mask, OBJ_RGB),
        "key points + palm pose": lambda: keypoints.hand_state_world(q, wrist),
        "d, V (dense nearest)": lambda: distances.nearest_points(kp, dense, dmask),
        "  voxel grid at s0": lambda: downsample.voxel_down_sample(dense, dmask, s0),
        "  farthest points (FPS)": lambda: downsample.farthest_point_sample(vox, vmask),
        "downsample to 32 (all)": lambda: downsample.downsample(dense, dmask),
        "process, no noise": lambda: perc.process(xyz, rgb, mask, q, wrist, tau),
        "process, sigma 1 cm": lambda: perc_noisy.process(xyz, rgb, mask, q, wrist, tau),
    }
    return {name: timed(fn, min_time) / n_env * 1e6 for name, fn in stages.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 16, 64])
    ap.add_argument("--per-camera", type=int, default=1000)
    ap.add_argument("--min-time", type=float, default=0.3, help="seconds per measurement")
    args = ap.parse_args()
    rows = {e: bench(e, args.per_camera, args.min_time) for e in args.envs}
    names = list(next(iter(rows.values())))
    print(f"us per environment, {2 * args.per_camera} camera points per env")
    print(f"{'stage':28s}" + "".join(f"{'E=' + str(e):>10s}" for e in args.envs))
    for name in names:
        print(f"{name:28s}" + "".join(f"{rows[e][name]:10.1f}" for e in args.envs))


if __name__ == "__main__":
    main()
