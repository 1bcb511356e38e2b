"""The ROS-free perception core: segmentation, Eq. 7 noise, down-sampling, d/V, filters, obs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grasp_msgs_py import hand, obs_layout
from grasp_perception_node import distances, downsample, filters, noise, segmentation
from grasp_perception_node.observation import Perception

OBJ = np.array([200, 40, 40], np.uint8)
OTHER = np.array([[128, 128, 128], [60, 60, 60], [40, 200, 40]], np.uint8)


def box_surface(n: int, rng: np.random.Generator, centre=(0.12, 0.0, 0.03), half=0.03):
    """n points on the five non-bottom faces of a box standing on the ground."""
    face = rng.integers(0, 5, n)
    p = rng.uniform(-1.0, 1.0, (n, 3))
    axis, sign = np.array([0, 0, 1, 1, 2])[face], np.array([-1.0, 1, -1, 1, 1])[face]
    p[np.arange(n), axis] = sign
    return p * half + np.asarray(centre)


def scene(counts, rng, n_total=None, colours=None):
    """Batched merged clouds: env e has counts[e] object points among background points."""
    n_total = n_total or max(max(counts) + 50, 60)
    e_n = len(counts)
    colours = np.broadcast_to(OBJ, (e_n, 3)) if colours is None else colours
    xyz = rng.uniform(-0.3, 0.3, (e_n, n_total, 3))
    rgb = OTHER[rng.integers(0, 3, (e_n, n_total))]
    mask = np.ones((e_n, n_total), bool)
    for e, c in enumerate(counts):  # test data set-up only
        cols = rng.choice(n_total - 5, c, replace=False)
        xyz[e, cols] = box_surface(c, rng)
        rgb[e, cols] = colours[e]
        mask[e, -5:] = False  # padding at the end of every env
        rgb[e, -5:] = colours[e]  # padded slots must be ignored even with the object colour
    return xyz, rgb, mask


# --- segmentation -----------------------------------------------------------------------------
def test_segmentation_keeps_exactly_the_object_coloured_points():
    rng = np.random.default_rng(0)
    n = 400
    xyz = rng.normal(size=(1, n, 3))
    kind = rng.integers(0, 5, n)
    tol = segmentation.COLOR_TOL
    rgb = np.empty((1, n, 3), np.uint8)
    rgb[0, kind == 0] = OBJ  # exact
    rgb[0, kind == 1] = OBJ + np.array([tol, -tol, tol], np.int16).astype(np.uint8)  # edge
    rgb[0, kind == 2] = OBJ + np.uint8(tol + 1)  # just outside
    rgb[0, kind == 3] = OTHER[0]
    rgb[0, kind == 4] = OTHER[2]
    mask = rng.random((1, n)) < 0.9
    dense, dmask, counts = segmentation.segment(xyz, rgb, mask, OBJ)
    want = ((kind == 0) | (kind == 1)) & mask[0]
    assert counts[0] == want.sum()
    np.testing.assert_array_equal(dense[0, : counts[0]], xyz[0, want])  # order kept
    assert dmask[0].sum() == counts[0] and np.all(dense[0, counts[0] :] == dense[0, counts[0] - 1])


def test_merge_and_per_env_colours():
    rng = np.random.default_rng(1)
    a = (rng.normal(size=(2, 5, 3)), np.broadcast_to(OBJ, (2, 5, 3)), None)
    b = (rng.normal(size=(2, 3, 3)), np.broadcast_to(OTHER[2], (2, 3, 3)), np.ones((2, 3), bool))
    xyz, rgb, mask = segmentation.merge_clouds([a, b])
    assert xyz.shape == (2, 8, 3) and mask.all()
    keep = segmentation.color_mask(rgb, np.stack([OBJ, OTHER[2]]), mask)
    assert keep[0].tolist() == [True] * 5 + [False] * 3
    assert keep[1].tolist() == [False] * 5 + [True] * 3
    np.testing.assert_array_equal(segmentation.rgb8((200 / 255, 40 / 255, 40 / 255, 1.0)), OBJ)


# --- noise (Eq. 7) ----------------------------------------------------------------------------
def test_noise_statistics_match_eq7():
    from scipy import stats

    sigma = 0.01
    n = 100_000
    base = np.random.default_rng(2).uniform(-1, 1, (n, 3))
    disp = noise.add_noise(base, sigma, np.random.default_rng(3)) - base
    r = np.linalg.norm(disp, axis=1)
    assert abs(r.mean() / (sigma * math.sqrt(2 / math.pi)) - 1.0) < 0.01
    assert stats.kstest(r, stats.halfnorm(scale=sigma).cdf).pvalue > 1e-3
    u = disp / r[:, None]
    assert np.all(np.abs(u.mean(axis=0)) < 0.01)  # uniform direction: zero mean ...
    np.testing.assert_allclose(np.cov(u.T), np.eye(3) / 3, atol=0.01)  # ... isotropic
    assert stats.kstest(u[:, 2], stats.uniform(-1, 2).cdf).pvalue > 1e-3  # z uniform on sphere
    assert noise.add_noise(base, 0.0, np.random.default_rng(3)) is base


def test_noise_moves_geometry_before_segmentation_only():
    rng = np.random.default_rng(4)
    xyz, rgb, mask = scene([300], rng)
    clean = Perception(1, OBJ).process(xyz, rgb, mask, np.zeros(8), np.zeros(4), np.zeros(4))
    p = Perception(1, OBJ, noise_sigma=0.01, rng=np.random.default_rng(5))
    noisy = p.process(xyz, rgb, mask, np.zeros(8), np.zeros(4), np.zeros(4))
    assert noisy.n_dense[0] == clean.n_dense[0] == 300  # same points segmented
    gap = np.linalg.norm(noisy.dense[0, :300] - clean.dense[0, :300], axis=1)
    assert 0.0 < gap.mean() < 0.03
    with pytest.raises(ValueError):
        Perception(1, OBJ, noise_sigma=0.01)  # noise needs a seeded generator


# --- down-sampling ----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [0, 1, 2, 5, 31, 32, 33, 2000])
def test_exactly_32_points(n):
    rng = np.random.default_rng(n)
    pts = box_surface(max(n, 1), rng)[None]
    mask = (np.arange(max(n, 1)) < n)[None]
    out = downsample.downsample(pts, mask)
    assert out.points.shape == (1, obs_layout.N_POINTS, 3)
    assert out.n_valid[0] == min(n, 32) and np.isfinite(out.points).all()
    if n == 0:
        assert not out.points.any()
        return
    # every P point is a real point (raw) or inside the cloud's box (voxel mean)
    lo, hi = pts[0, :n].min(0) - 1e-12, pts[0, :n].max(0) + 1e-12
    assert np.all((out.points[0] >= lo) & (out.points[0] <= hi))
    if n <= 32:  # all real points taken once, padding repeats the first pick
        k = out.n_valid[0]
        assert {tuple(p) for p in out.points[0, :k]} == {tuple(p) for p in pts[0, :n]}
        assert np.all(out.points[0, k:] == out.points[0, 0])
    else:
        assert len({tuple(p) for p in out.points[0]}) == 32  # 32 distinct points
    if n == 2000:
        assert VOXEL_OK(out)


def VOXEL_OK(out) -> bool:  # noqa: N802 - reads as a predicate in the assert above
    n = out.n_voxels[0]
    return bool(np.isfinite(out.voxel_size[0]) and downsample.VOXEL_BAND[0] <= n)


def test_downsample_is_deterministic_and_degenerate_clouds_do_not_crash():
    rng = np.random.default_rng(6)
    pts = np.stack([box_surface(1500, rng), np.zeros((1500, 3)) + 0.1])  # second: all equal
    mask = np.ones((2, 1500), bool)
    a, b = downsample.downsample(pts, mask), downsample.downsample(pts.copy(), mask.copy())
    np.testing.assert_array_equal(a.points, b.points)
    assert a.n_valid.tolist() == [32, 32] and np.isnan(a.voxel_size[1])
    np.testing.assert_array_equal(a.points[1], np.full((32, 3), 0.1))


def test_numpy_voxel_grid_equals_open3d():
    rng = np.random.default_rng(7)
    clouds = [
        rng.uniform(-0.1, 0.2, (700, 3)),
        box_surface(1200, rng),
        np.round(rng.uniform(0, 0.1, (500, 3)), 2),  # on voxel boundaries for size 0.01
        rng.normal(0.5, 0.02, (300, 3)),
    ]
    sizes = np.array([0.02, 0.011, 0.01, 0.004])
    width = max(len(c) for c in clouds)
    xyz = np.zeros((len(clouds), width, 3))
    mask = np.zeros((len(clouds), width), bool)
    for e, c in enumerate(clouds):  # test set-up
        xyz[e, : len(c)] = c
        mask[e, : len(c)] = True
    cent, cmask, n = downsample.voxel_down_sample(xyz, mask, sizes)
    for e, c in enumerate(clouds):  # one open3d reference per cloud
        ref = downsample.open3d_voxel_down_sample(c, sizes[e])
        ours = cent[e, cmask[e]]
        assert n[e] == len(ref)
        np.testing.assert_allclose(_sorted_rows(ours), _sorted_rows(ref), rtol=0, atol=1e-9)
    assert downsample.voxel_counts(xyz, mask, sizes).tolist() == n.tolist()


def test_sorting_voxel_path_equals_bitmap_path(monkeypatch):
    rng = np.random.default_rng(12)
    xyz = np.stack([rng.uniform(0, 1.0, (400, 3)), box_surface(400, rng)])  # 1 m: huge grid
    mask = np.ones((2, 400), bool)
    bitmap = downsample.voxel_down_sample(xyz, mask, np.array([0.05, 0.01]))
    monkeypatch.setattr(downsample, "_use_bitmap", lambda cells, n: False)
    sort = downsample.voxel_down_sample(xyz, mask, np.array([0.05, 0.01]))
    for a, b in zip(bitmap, sort, strict=True):
        np.testing.assert_array_equal(a, b)
    ref = downsample.open3d_voxel_down_sample(xyz[0], 0.05)
    assert sort[2][0] == len(ref)


def test_wide_candidate_sets_are_capped():
    rng = np.random.default_rng(13)
    # 600 points in a 2 mm cube: < 32 voxels even at SIZE_MIN, so FPS runs on strided raw points
    xyz = (0.1 + rng.uniform(-0.001, 0.001, (600, 3)))[None]
    out = downsample.downsample(xyz, np.ones((1, 600), bool))
    assert out.n_valid[0] == 32 and np.isnan(out.voxel_size[0])
    assert len({tuple(p) for p in out.points[0]}) == 32


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(np.round(a, 9).T[::-1])]


# --- d, V -------------------------------------------------------------------------------------
def test_nearest_points_match_brute_force():
    rng = np.random.default_rng(8)
    counts = [300, 1, 0, 77]
    xyz = rng.uniform(-0.2, 0.2, (4, 300, 3))
    mask = np.arange(300) < np.array(counts)[:, None]
    kp = rng.uniform(-0.2, 0.2, (4, hand.N_KEYPOINTS, 3))
    kp[0, 3] = xyz[0, 10]  # a key point on the cloud: d = 0, V = 0
    near = distances.nearest_points(kp, xyz, mask)
    for e, c in enumerate(counts):  # brute force reference
        if c == 0:
            assert np.all(near.d[e] == distances.D_MAX) and not near.v[e].any()
            np.testing.assert_array_equal(near.points[e], kp[e])
            continue
        gap = np.linalg.norm(kp[e][:, None] - xyz[e, :c][None], axis=-1)
        j = gap.argmin(axis=1)
        np.testing.assert_allclose(near.d[e], gap.min(axis=1), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(near.index[e], j)
        diff = xyz[e, j] - kp[e]
        dist = np.linalg.norm(diff, axis=1, keepdims=True)
        want = np.divide(diff, dist, out=np.zeros_like(diff), where=dist > 0)
        np.testing.assert_allclose(near.v[e], want, atol=1e-12)
    assert near.d[0, 3] == 0.0 and not near.v[0, 3].any()
    r = hand.yaw_matrix(np.array([0.3, -1.0, 0.0, 2.0]))
    v_palm = distances.vectors_to_palm(near.v, r)
    np.testing.assert_allclose(np.einsum("eji,ekj->eki", r, near.v), v_palm, atol=1e-15)


# --- filters ----------------------------------------------------------------------------------
def test_lowpass_step_response_matches_alpha():
    f = filters.LowPass(10.0, 25.0, (3, 2))
    alpha = 1.0 - math.exp(-2 * math.pi * 10.0 / 25.0)
    assert f.alpha == pytest.approx(alpha)
    f.reset(0.0)
    for k in range(1, 6):
        y = f(np.ones((3, 2)))
        np.testing.assert_allclose(y, 1.0 - (1.0 - alpha) ** k)
    f.reset(np.array([5.0, 6.0]), mask=np.array([False, True, False]))
    y = f(np.ones((3, 2)))
    np.testing.assert_allclose(y[1], np.array([5.0, 6.0]) + alpha * (1 - np.array([5.0, 6.0])))
    np.testing.assert_allclose(y[0], 1.0 - (1.0 - alpha) ** 6)
    g = filters.LowPass(2.0, 25.0, (1, 1))  # no reset: the first sample passes through
    assert g(np.full((1, 1), 3.0))[0, 0] == 3.0
    assert set(filters.DEFAULT_CUTOFFS) == {"q", "tau"}


# --- observation ------------------------------------------------------------------------------
def _proprio(e_n, rng):
    q = rng.uniform(0.0, 1.0, (e_n, 8))
    wrist = np.zeros((e_n, 4))
    wrist[:, :2] = rng.uniform(-0.05, 0.05, (e_n, 2))
    wrist[:, 3] = rng.uniform(-4.0, 4.0, e_n)  # beyond pi: theta must be wrapped
    tau = rng.uniform(-1.0, 1.0, (e_n, 4))
    return q, wrist, tau


def test_observation_uses_the_layout():
    rng = np.random.default_rng(9)
    e_n = 3
    xyz, rgb, mask = scene([500, 20, 0], rng)
    q, wrist, tau = _proprio(e_n, rng)
    perc = Perception(e_n, OBJ)
    q0, tau0 = rng.uniform(0, 1, (e_n, 8)), rng.uniform(-1, 1, (e_n, 4))
    perc.reset(np.arange(e_n), q0, tau0)
    res = perc.process(xyz, rgb, mask, q, wrist, tau)
    s = obs_layout.SLICES
    assert res.obs.shape == (e_n, obs_layout.SIZE)
    rot, pos = hand.palm_pose_world(wrist)
    p_palm = np.einsum("eji,ekj->eki", rot, res.points - pos[:, None])
    p_palm[2] = 0.0  # no object point: P is zeros
    np.testing.assert_allclose(res.obs[:, s["P"]].reshape(e_n, 32, 3), p_palm, atol=1e-12)
    a_q = perc.q_filter.alpha
    np.testing.assert_allclose(res.obs[:, s["q"]], q0 + a_q * (q - q0), atol=1e-12)
    a_t = perc.tau_filter.alpha
    np.testing.assert_allclose(res.obs[:, s["tau"]], tau0 + a_t * (tau - tau0), atol=1e-12)
    theta = res.obs[:, s["theta"]][:, 0]
    assert np.all((theta >= -math.pi) & (theta < math.pi))
    np.testing.assert_allclose(np.cos(theta), np.cos(wrist[:, 3]), atol=1e-12)
    np.testing.assert_allclose(np.sin(theta), np.sin(wrist[:, 3]), atol=1e-12)
    np.testing.assert_array_equal(res.obs[:, s["d"]], res.d)
    v_palm = np.einsum("eji,ekj->eki", rot, res.v)
    np.testing.assert_allclose(res.obs[:, s["V"]].reshape(e_n, 16, 3), v_palm, atol=1e-12)
    np.testing.assert_array_equal(res.obs[:, s["valid"]][:, 0], [1.0, 20 / 32, 0.0])
    kp, kn = hand.keypoints_world(q, wrist)
    np.testing.assert_array_equal(res.keypoints, kp)
    np.testing.assert_array_equal(res.normals, kn)
    assert res.n_dense.tolist() == [500, 20, 0]
    # the reward's shared products are consistent with the observation
    gap = np.linalg.norm(res.nearest - res.keypoints, axis=-1)
    np.testing.assert_allclose(res.d[:2], gap[:2], atol=1e-12)
    assert np.all(res.d[2] == distances.D_MAX) and not res.v[2].any()
    # a second, different step: q filtered from the previous output
    res2 = perc.process(xyz, rgb, mask, q * 0.5, wrist, tau)
    want = res.q + a_q * (q * 0.5 - res.q)
    np.testing.assert_allclose(res2.obs[:, s["q"]], want, atol=1e-12)


def test_batched_equals_loop_of_single_frames_and_is_deterministic():
    rng = np.random.default_rng(10)
    counts = [0, 10, 40, 500, 1500]
    colours = np.array([OBJ, OBJ, [30, 30, 220], OBJ, [220, 220, 30]], np.uint8)
    xyz, rgb, mask = scene(counts, rng, n_total=1700, colours=colours)
    q, wrist, tau = _proprio(len(counts), rng)
    batched = Perception(len(counts), colours).process(xyz, rgb, mask, q, wrist, tau)
    again = Perception(len(counts), colours).process(xyz, rgb, mask, q, wrist, tau)
    np.testing.assert_array_equal(batched.obs, again.obs)
    for e in range(len(counts)):  # the reference: one frame at a time
        m = mask[e]
        single = Perception(1, colours[e]).process(
            xyz[e, m],
            rgb[e, m],
            None,
            q[e],
            wrist[e],
            tau[e],  # unbatched inputs -> E = 1
        )
        assert single.obs.shape == (1, obs_layout.SIZE)
        np.testing.assert_allclose(single.obs[0], batched.obs[e], rtol=0, atol=1e-12)
        assert single.n_valid[0] == batched.n_valid[e] == min(counts[e], 32)
        k = counts[e]
        np.testing.assert_array_equal(single.dense[0, :k], batched.dense[e, :k])
    noisy = [
        Perception(5, colours, noise_sigma=0.01, rng=np.random.default_rng(11)).process(
            xyz, rgb, mask, q, wrist, tau
        )
        for _ in range(2)
    ]
    np.testing.assert_array_equal(noisy[0].obs, noisy[1].obs)  # seeded noise: reproducible


def test_reset_selected_envs_only():
    perc = Perception(4, OBJ)
    perc.reset([2, 0], np.array([np.full(8, 2.0), np.full(8, 0.5)]), np.zeros(4))
    assert np.all(perc.q_filter.state[0] == 0.5) and np.all(perc.q_filter.state[2] == 2.0)
    assert not perc.q_filter._primed[1]
