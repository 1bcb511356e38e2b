"""Simulator core: hand kinematics and actuation, contacts, cameras, disturbances, lift/shake."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_msgs_py import hand
from grasp_policy_node.baseline import BaselineController, BaselineParams
from grasp_sim_node import lift, objects, placement, scene
from grasp_sim_node import sim as simmod
from grasp_sim_node.sim import GraspSim


@pytest.fixture(scope="module")
def cube():
    return objects.load_object("cube")


@pytest.fixture()
def sim(cube):
    return GraspSim([cube], n_envs=1)


def _close(sim: GraspSim, prox: float, spread: float = 0.0, steps: int = 50) -> None:
    sim.set_command(np.zeros((sim.n_envs, 3)), np.tile([spread, prox, prox, prox], (sim.n_envs, 1)))
    for _ in range(steps):
        sim.step()


def test_joint_ranges_and_coupling(sim):
    sim.reset([0], [0], np.array([[0.45, 0.2]]))  # object far away: the fingers close freely
    _close(sim, np.radians(60), spread=np.radians(10))
    q = sim.finger_q()[0]
    i = hand.FINGER_JOINTS.index
    for f in hand.FINGERS:
        prox, dist = q[i(f"{f}_prox")], q[i(f"{f}_dist")]
        assert prox == pytest.approx(np.radians(60), abs=np.radians(3))
        assert dist / prox == pytest.approx(hand.COUPLING, rel=0.02)
    # spread: one motor, fingers 1 and 2 move symmetrically
    assert q[i("f1_spread")] == pytest.approx(np.radians(10), abs=np.radians(2))
    assert q[i("f2_spread")] == pytest.approx(q[i("f1_spread")], abs=1e-3)
    # commands beyond the ranges are clipped and the joint limits hold
    sim.set_command(np.zeros((1, 3)), np.array([[10.0, 10.0, 10.0, 10.0]]))
    for _ in range(50):
        sim.step()
    q = sim.finger_q()[0]
    for name, (lo, hi) in hand.JOINT_RANGES.items():
        assert lo - np.radians(1) <= q[i(name)] <= hi + np.radians(1), name


def _flexion_trace(sim: GraspSim, target: float, periods: int, split: int = 1) -> np.ndarray:
    """Finger joints (substeps + 1, 8) while every finger is commanded to `target` at once,
    each control period stepped in `split` equal calls (the sim node's ticks)."""
    qs = [sim.finger_q()[0]]
    for _ in range(periods):
        sim.set_command(np.zeros((1, 3)), np.array([[0.0, target, target, target]]))
        for _ in range(split):
            for _ in range(sim.cfg.n_substeps // split):
                sim.step(1)
                qs.append(sim.finger_q()[0])
    return np.array(qs)


def test_finger_motion_is_limited_to_the_hands_speed(sim):
    """A target 1.6 rad away is reached no faster than the BH8's flexion speed (QDOT_MAX: about
    1 s for the 140 deg range), whatever the command; a nearby target within one period."""
    sim.reset([0], [0], np.array([[0.45, 0.2]]))  # nothing in the way
    i = hand.FINGER_JOINTS.index
    qs = _flexion_trace(sim, 1.6, periods=25)
    dt = sim.dt
    for f in hand.FINGERS:
        tendon = qs[:, i(f"{f}_prox")] + qs[:, i(f"{f}_dist")]
        # mean speed over any 0.1 s: the setpoint's limit plus the servo's catching up
        w = int(round(0.1 / dt))
        speed = np.abs(tendon[w:] - tendon[:-w]) / (w * dt)
        assert speed.max() <= 1.06 * scene.finger_rate(1), f
        reached = np.argmax(np.abs(qs[:, i(f"{f}_prox")] - 1.6) < 0.05) * dt
        assert reached >= 0.95 * 1.6 / hand.QDOT_MAX[1], f
        assert reached <= 1.6 / hand.QDOT_MAX[1] + 0.1, f  # and not much slower
    # (the unlimited PD layer took 0.09 s for this.) A small step's setpoint lands within one
    # control period and stays; the joint follows it
    qs = _flexion_trace(sim, 1.55, periods=1)
    np.testing.assert_allclose(sim.act[0, sim.finger_actadr], sim.finger_target[0], atol=1e-12)
    qs = _flexion_trace(sim, 1.55, periods=4)
    np.testing.assert_allclose(sim.act[0, sim.finger_actadr], sim.finger_target[0], atol=1e-12)
    assert abs(qs[-1, i("f1_prox")] - 1.55) < 0.02


def test_finger_speed_scale_scales_the_limit_and_1_is_the_hand(cube):
    """A curriculum's faster fingers (EnvConfig.finger_speed_scale): at 3x the same flexion
    takes a third of the time; set back to 1, the simulator moves exactly as a fresh one."""

    def reach_time(s: GraspSim) -> float:
        s.reset([0], [0], np.array([[0.45, 0.2]]))
        qs = _flexion_trace(s, 1.6, periods=25)
        return np.argmax(np.abs(qs[:, hand.FINGER_JOINTS.index("f1_prox")] - 1.6) < 0.05) * s.dt

    fast = GraspSim([cube], n_envs=1)
    fast.set_finger_speed_scale(3.0)
    np.testing.assert_array_equal(fast.finger_rate, 3.0 * GraspSim([cube], 1).finger_rate)
    t1, t3 = reach_time(GraspSim([cube], n_envs=1)), reach_time(fast)
    assert t3 < 0.5 * t1, (t1, t3)
    assert t3 >= 0.95 * 1.6 / (3.0 * hand.QDOT_MAX[1])
    fast.set_finger_speed_scale(1.0)
    fresh = GraspSim([cube], n_envs=1)
    for s in (fast, fresh):
        s.reset([0], [0], np.array([[0.06, 0.0]]), wrist=np.zeros((1, 4)))
    np.testing.assert_array_equal(_flexion_trace(fast, 2.4, 6), _flexion_trace(fresh, 2.4, 6))
    with pytest.raises(ValueError, match="positive"):
        fast.set_finger_speed_scale(0.0)


def test_setpoints_do_not_depend_on_how_a_period_is_stepped(cube):
    """The node steps a control period in ticks, the env in one call: the same trajectory,
    bit for bit (the setpoint speed is set once per command)."""
    runs = []
    for split in (1, 5):
        s = GraspSim([cube], n_envs=1)
        s.reset([0], [0], np.array([[0.06, 0.0]]), wrist=np.zeros((1, 4)))
        runs.append(np.concatenate([_flexion_trace(s, t, 6, split) for t in (2.4, 0.3, 1.2)]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_torque_switch_distal_keeps_closing_when_proximal_blocked(sim):
    # the cube sits between the fingers just in front of the palm: the proximal links touch its
    # sides almost at once, and the distal links keep closing round it.
    sim.reset([0], [0], np.array([[0.06, 0.0]]), wrist=np.array([[0.0, 0.0, 0.0, 0.0]]))
    _close(sim, hand.PROX_RANGE[1], steps=40)
    q = sim.finger_q()[0]
    i = hand.FINGER_JOINTS.index
    assert q[i("f3_prox")] < np.radians(115)  # stopped by the cube, far from its 140 deg limit
    assert q[i("f3_dist")] > np.radians(40)  # the distal link closed on regardless
    assert q[i("f3_dist")] / q[i("f3_prox")] > 1.15 * hand.COUPLING


def test_torques_are_readable_and_limited(sim):
    sim.reset([0], [0], np.array([[0.06, 0.0]]))
    _close(sim, hand.PROX_RANGE[1], steps=30)
    tau = sim.finger_tau()[0]
    assert np.all(np.abs(tau) <= hand.TAU_MAX + 1e-9)
    assert tau[3] > 0.5 * hand.TAU_MAX[3]  # finger 3 squeezes the cube


def test_inner_and_outer_contact_labels(sim, cube):
    h = cube.box_half[0]
    # against the palm's grasping surface
    sim.reset([0], [0], np.array([[h - 0.001, 0.0]]))
    sim.step(1)
    c = sim.contacts()
    assert c.inner_parts[0, hand.GRASP_PARTS.index("palm")] and not c.outer[0]
    # against the back of finger 3's proximal link, pointing forward (its outer side faces +y)
    y = hand.A1 + hand.LINK_THICKNESS / 2 + h - 0.001
    q = np.zeros((1, 8))
    q[0, hand.FINGER_JOINTS.index("f3_prox")] = np.pi / 2
    sim.reset([0], [0], np.array([[hand.KNUCKLE_X + 0.05, y]]), finger_q=q)
    sim.step(1)
    c = sim.contacts()
    assert c.outer[0] and not c.inner_parts[0].any()
    names = [g.name for g in scene.HAND_GEOMS]
    assert c.geom_counts[0, names.index("f3_prox_out")] > 0


def test_slide_distance_matches_friction(sim):
    v0 = 1.0
    sim.reset([0], [0], np.array([[0.3, -0.2]]), obj_vel=np.array([[0.0, v0]]))
    start = sim.object_pose()[0][0].copy()
    for _ in range(40):
        sim.step()
    moved = np.linalg.norm(sim.object_pose()[0][0, :2] - start[:2])
    expected = v0**2 / (2 * 0.8 * 9.81)
    assert moved == pytest.approx(expected, rel=0.15)
    assert np.linalg.norm(sim.object_vel()[0, :3]) < 1e-2


def test_carried_object_keeps_speed_until_contact(sim):
    v = np.array([[-0.15, 0.0]])  # towards the palm
    sim.reset([0], [0], np.array([[0.4, 0.0]]), carried_vel=v)
    xy, touched_at = [], None
    for k in range(90):
        sim.step()
        if sim.contacts().geom_counts.sum() > 0 and touched_at is None:
            touched_at = k
        xy.append(sim.object_com()[0, :2].copy())
    assert touched_at is not None and touched_at > 30
    # mean speed over 0.4 s windows while carried (contacts make the instant speed jitter)
    xy = np.array(xy[5:touched_at])
    window = np.linalg.norm(xy[10:] - xy[:-10], axis=1) / (10 * sim.control_dt)
    assert np.all(np.abs(window - 0.15) < 0.015), window
    assert not sim.dist.drive_on[0]  # let go at the first contact


def test_disturbances(sim):
    sim.reset([0], [0], np.array([[0.3, 0.0]]))
    sim.push([0], np.array([[0.0, 0.5, 0.0]]))
    assert sim.object_vel()[0, 1] == pytest.approx(0.5)
    sim.reset([0], [0], np.array([[0.3, 0.0]]))
    sim.apply_force([0], np.array([[0.0, 0.0, 3.0]]), duration=0.1)  # > weight: it lifts
    sim.step(25)
    assert sim.object_pose()[0][0, 2] > 0.001
    assert sim.dist.remaining[0] == 25
    sim.step(50)
    assert sim.dist.remaining[0] == 0 and not sim.dist.force.any()
    sim.teleport([0], np.array([[0.2, 0.1, 0.0]]))
    assert sim.object_pose()[0][0, :2] == pytest.approx([0.2, 0.1])


def test_shake_force_is_12N_redrawn_every_0_3s(sim):
    sim.reset([0], [0], np.array([[0.3, 0.0]]))
    res = lift.lift_test(sim, shake=True, rng=np.random.default_rng(3))[0]
    f = np.array(res.shake_forces)
    assert np.allclose(np.linalg.norm(f, axis=1), 12.0)
    t = np.array(res.shake_times)
    assert np.allclose(np.diff(t), 0.3)
    assert t[0] == pytest.approx(1.5)  # once the hand is at the top
    assert len(np.unique(f.round(6), axis=0)) == len(f)
    assert not res.success and res.reason == "dropped"  # nothing was held


def _baseline_episode(sim: GraspSim, params: BaselineParams, steps: int = 200) -> None:
    """The scripted baseline on ground-truth segmentation (geom ids) of the camera clouds."""
    ctl = BaselineController(sim.n_envs, params)
    body = sim.obj_body[sim.active]
    for _ in range(steps):
        cl = sim.cast()
        mask = sim.model.geom_bodyid[np.maximum(cl.geom, 0)] == body[:, None]
        mask &= cl.mask
        r, p = sim.palm_pose()
        pts = np.einsum("eji,emj->emi", r, cl.xyz - p[:, None])
        kp, _ = hand.keypoints_palm(sim.finger_q())
        dd = np.linalg.norm(kp[:, :, None] - pts[:, None], axis=-1)
        dd = np.where(mask[:, None], dd, np.inf).min((1, 2))
        n = np.maximum(mask.sum(1), 1)
        centroid = (pts * mask[..., None]).sum(1) / n[:, None]
        v, f = ctl.act(centroid, mask.any(1), dd, sim.finger_q())
        sim.set_command(v, f)
        sim.step()


def test_baseline_grasps_cube_and_passes_lift(sim):
    sim.reset([0], [0], np.array([[0.3, 0.05]]), obj_yaw=[0.2])
    _baseline_episode(sim, BaselineParams(threshold=0.03, torque=1.6))
    # the cameras still see the object while the hand encloses it
    cl = sim.cast()
    seen = cl.mask[0] & (sim.model.geom_bodyid[np.maximum(cl.geom[0], 0)] == sim.obj_body[0])
    assert sim.contacts().links[0] >= 2 and seen.sum() >= 60, seen.sum()
    res = lift.lift_test(sim)[0]
    assert res.success, res
    assert res.clearance > 0.1


def test_counters_only_on_the_last_substep_change_nothing(cube):
    """Contact counters are computed on each step call's last substep only: the trajectory and
    the counters equal those of computing them on every substep (a timed force splits a call
    into chunks; the lift test steps 10 substeps at a time)."""

    def run(every_substep: bool):
        sim = GraspSim([cube], n_envs=2)
        if every_substep:  # the sensor switch does nothing: counters on every substep
            sim._sensors = lambda on: None
        else:  # the switch reaches the simulations' models
            sim._sensors(False)
            assert sim.batch.get_model(1).opt.disableflags & simmod.SENSORS_OFF
            sim._sensors(True)
            assert not sim.batch.get_model(1).opt.disableflags & simmod.SENSORS_OFF
        sim.reset(
            np.arange(2),
            np.zeros(2, int),
            np.array([[0.3, 0.05], [0.28, -0.03]]),
            obj_yaw=[0.2, -0.4],
        )
        _baseline_episode(sim, BaselineParams(threshold=0.03, torque=1.6), steps=120)
        counts = [sim.sensordata.copy()]
        sim.apply_force([1], np.array([[0.0, 2.0, 0.0]]), duration=0.05)  # ends mid-call
        for _ in range(3):
            sim.step()
            counts.append(sim.sensordata.copy())
        res = lift.lift_test(sim)
        return sim.qpos.copy(), np.array(counts), [r.as_dict() for r in res]

    qpos, counts, lifted = run(every_substep=False)
    ref_qpos, ref_counts, ref_lifted = run(every_substep=True)
    assert counts[0].sum() > 0 and lifted[0]["success"]  # it grasped: contacts were counted
    np.testing.assert_array_equal(qpos, ref_qpos)
    np.testing.assert_array_equal(counts, ref_counts)
    assert lifted == ref_lifted


def test_camera_points_lie_on_true_surface(sim, cube):
    sim.reset([0], [0], np.array([[0.3, 0.1]]), obj_yaw=[0.5])
    cl = sim.cast()
    obj = sim.model.geom_bodyid[np.maximum(cl.geom[0], 0)] == sim.obj_body[0]
    obj &= cl.mask[0]
    pts = cl.xyz[0, obj]
    assert len(pts) > 100
    pos, quat = sim.object_pose()
    w, x, y, z = quat[0]
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    local = (pts - pos[0]) @ r - np.array([0, 0, cube.box_half[2]])
    err = np.abs(np.abs(local).max(axis=1) - cube.box_half[0])
    assert err.max() < 1e-3
    # colours: every object point carries the object's own colour
    assert np.all(cl.rgb[0, obj] == sim.obj_rgb[0])


def test_roi_cast_equals_full_frame_for_object_points(cube):
    sim = GraspSim([cube, cube], n_envs=3)
    rng = np.random.default_rng(0)
    xy = np.array([placement.sample_placement(rng, cube).xy for _ in range(3)])
    sim.reset(np.arange(3), np.array([0, 1, 1]), xy, obj_yaw=rng.uniform(0, 6, 3))
    roi, full = sim.cast(roi=True), sim.cast(roi=False)
    for e in range(3):
        body = sim.obj_body[sim.active[e]]
        key = []
        for c in (roi, full):
            sel = c.mask[e] & (sim.model.geom_bodyid[np.maximum(c.geom[e], 0)] == body)
            order = np.lexsort((c.pixel[e, sel], c.camera[e, sel]))
            key.append(c.xyz[e, sel][order])
        assert len(key[0]) > 50
        np.testing.assert_array_equal(key[0], key[1])
    assert roi.mask.shape[1] < full.mask.shape[1] / 4


def test_same_seed_same_trajectory(cube):
    def run() -> np.ndarray:
        sim = GraspSim([cube], n_envs=2)
        rng = np.random.default_rng(7)
        xy = np.array([placement.sample_placement(rng, cube).xy for _ in range(2)])
        sim.reset(np.arange(2), np.zeros(2, int), xy)
        for _ in range(30):
            sim.set_command(rng.uniform(-0.3, 0.3, (2, 3)), rng.uniform(0, 1.5, (2, 4)))
            sim.step()
        return sim.qpos.copy()

    np.testing.assert_array_equal(run(), run())


def test_batched_equals_single(cube):
    rng = np.random.default_rng(11)
    xy = np.array([placement.sample_placement(rng, cube).xy for _ in range(3)])
    cmds = [(rng.uniform(-0.3, 0.3, (3, 3)), rng.uniform(0, 1.5, (3, 4))) for _ in range(20)]
    batched = GraspSim([cube], n_envs=3)
    batched.reset(np.arange(3), np.zeros(3, int), xy)
    for v, f in cmds:
        batched.set_command(v, f)
        batched.step()
    for e in range(3):
        single = GraspSim([cube], n_envs=1)
        single.reset([0], [0], xy[e : e + 1])
        for v, f in cmds:
            single.set_command(v[e : e + 1], f[e : e + 1])
            single.step()
        np.testing.assert_array_equal(single.qpos[0], batched.qpos[e])


def test_placement_is_in_the_area_and_clear_of_the_hand(cube):
    rng = np.random.default_rng(0)
    r = placement.footprint_radius(cube)
    for _ in range(200):
        p = placement.sample_placement(rng, cube)
        assert placement.AREA_X[0] <= p.xy[0] <= placement.AREA_X[1]
        assert placement.AREA_Y[0] <= p.xy[1] <= placement.AREA_Y[1]
        assert np.linalg.norm(p.xy) - r >= placement.MIN_DISTANCE
    with pytest.raises(ValueError, match="motion"):
        placement.sample_placement(rng, cube, motion="flying")


def test_yaw_quaternions_are_the_wrists_yaw_rotations():
    """hand.yaw_quat (the object's start orientation, the published palm pose) turns by the
    same rotation as hand.yaw_matrix (the wrist's kinematics), batched or not."""
    from grasp_msgs_py import hand

    yaw = np.array([[0.0, 0.3], [-2.0, np.pi]])
    q = hand.yaw_quat(yaw)
    assert q.shape == (2, 2, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(hand.quat_to_mat(q), hand.yaw_matrix(yaw), atol=1e-15)
    np.testing.assert_allclose(hand.quat_to_mat(hand.yaw_quat(0.3)), hand.yaw_matrix(0.3))


def test_a_lying_placement_turns_the_object_onto_its_side_on_the_ground():
    """orientation(yaw, tip): the yaw alone is the upright start's quaternion; a tip turns the
    body's z axis horizontal (a quarter turn about the axis at angle tip, then the yaw), and
    rest_height sets its lowest collision vertex on the ground. A lying tall box's footprint is
    wider than its upright one, and the placement keeps it clear of the hand."""
    from grasp_sim_node.sim import GraspSim, quat_to_mat

    box = objects.load_object("006_mustard_bottle")
    yaw = 0.7
    np.testing.assert_allclose(
        placement.orientation(yaw), [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], atol=1e-15
    )
    for tip in (0.0, 1.0, np.pi / 2):
        rot = quat_to_mat(placement.orientation(yaw, tip))
        assert abs(rot[2, 2]) < 1e-12  # the body's z axis lies in the ground plane
        # the turn is about the body axis (cos tip, sin tip, 0): it stays horizontal
        axis = rot @ np.array([np.cos(tip), np.sin(tip), 0.0])
        assert abs(axis[2]) < 1e-12
        # ... and the yaw turns it in the plane
        assert np.arctan2(axis[1], axis[0]) == pytest.approx(
            (tip + yaw + np.pi) % (2 * np.pi) - np.pi
        )
        z = placement.rest_height(box, placement.orientation(yaw, tip))
        lowest = (np.concatenate(box.convex_parts) @ rot.T)[:, 2].min() + z
        assert z > 0.02 and lowest == pytest.approx(0.0, abs=1e-12)
    assert placement.rest_height(box, placement.orientation(yaw)) == pytest.approx(0, abs=1e-3)
    assert placement.footprint_radius(box, 0.0) > 1.5 * placement.footprint_radius(box)
    rng = np.random.default_rng(0)
    sim = GraspSim([box], n_envs=1)
    for _ in range(20):
        p = placement.sample_placement(rng, box, lying=True)
        r = placement.footprint_radius(box, p.tip)
        assert np.linalg.norm(p.xy) - r >= placement.MIN_DISTANCE
        q = placement.orientation(p.yaw, p.tip)
        sim.reset([0], [0], p.xy[None], obj_quat=q[None], obj_z=[placement.rest_height(box, q)])
        assert not sim.contacts().geom_counts.any()  # clear of the open hand
    # the upright streams are unchanged: lying draws its tip first, only when asked
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    assert placement.sample_placement(a, box).yaw == placement.sample_placement(b, box).yaw


def test_keypoint_sites_match_numpy_kinematics(sim):
    import mujoco

    rng = np.random.default_rng(2)
    q = np.array(
        [rng.uniform(lo, hi) for lo, hi in (hand.JOINT_RANGES[j] for j in hand.FINGER_JOINTS)]
    )
    q[hand.FINGER_JOINTS.index("f2_spread")] = q[hand.FINGER_JOINTS.index("f1_spread")]
    wrist = np.array([0.1, -0.05, 0.0, 0.7])
    sim.reset([0], [0], np.array([[0.45, 0.2]]), finger_q=q[None], wrist=wrist[None])
    d = sim.get_data(0)
    mujoco.mj_kinematics(sim.model, d)
    sites = np.array([d.site(n).xpos for n in hand.KEYPOINT_NAMES])
    kp, _ = hand.keypoints_world(q, wrist)
    np.testing.assert_allclose(sites, kp, atol=1e-9)
    np.testing.assert_allclose(d.site("palm").xpos, hand.palm_pose_world(wrist)[1], atol=1e-9)


def test_optical_frame_points_are_depth_times_pixel_ray(sim):
    sim.reset([0], [0], np.array([[0.3, 0.0]]))
    cl = sim.cast(roi=False)
    for cam in (0, 1):
        xyz, sel = cl.optical(sim.rig, cam)
        ray = sim.rig.dirs_opt[cam][cl.pixel[0, sel[0]]]  # z = 1 rays through the pixels
        np.testing.assert_allclose(xyz[0, sel[0]], ray * cl.depth[0, sel[0], None], atol=1e-9)
        assert np.allclose(xyz[0, sel[0], 2], cl.depth[0, sel[0]])  # z is the depth
        img = sim.depth_image(0, cam)
        np.testing.assert_allclose(img.ravel()[cl.pixel[0, sel[0]]], cl.depth[0, sel[0]], rtol=1e-6)


def test_baseline_defaults_are_the_committed_grid_search_best():
    import json
    from pathlib import Path

    from grasp_policy_node import baseline

    path = Path(baseline.__file__).parent / "data" / "baseline_search.json"
    best = json.loads(path.read_text())["best"]
    p = BaselineParams()
    assert (p.threshold, p.torque) == (best["threshold"], best["torque"])


def test_camera_points_lie_on_a_mesh_objects_surface():
    import open3d as o3d

    apple = objects.load_object("013_apple")
    sim = GraspSim([apple], n_envs=1)
    sim.reset([0], [0], np.array([[0.3, -0.1]]), obj_yaw=[1.0])
    cl = sim.cast()
    sel = cl.mask[0] & (sim.model.geom_bodyid[np.maximum(cl.geom[0], 0)] == sim.obj_body[0])
    assert sel.sum() > 50
    pos, quat = sim.object_pose()
    w, x, y, z = quat[0]
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    local = (cl.xyz[0, sel] - pos[0]) @ r
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(apple.visual_vertices.astype(np.float32)),
        o3d.core.Tensor(apple.visual_faces.astype(np.uint32)),
    )
    dist = scene.compute_distance(o3d.core.Tensor(local.astype(np.float32))).numpy()
    assert dist.max() < 1e-3, dist.max()


def _shallow_grasp_sim(names: list[str]) -> GraspSim:
    """One env per object, each held at the finger tips (the hand hides part of it)."""
    from grasp_sim_node import key_states

    specs = [objects.load_object(n) for n in names]
    sim = GraspSim(specs, n_envs=len(specs))
    for e, spec in enumerate(specs):
        ks = key_states.shallow_grasp(np.random.default_rng(e), spec)
        key_states.reset_to(sim, e, e, ks)
    return sim


def test_hybrid_cast_matches_mujoco_casting_everything():
    """Embree on the object + MuJoCo on the hand and ground = MuJoCo's mj_ray on all of it."""
    from grasp_sim_node.sim import RAY_GROUPS

    sim = _shallow_grasp_sim(["cube", "005_tomato_soup_can", "006_mustard_bottle"])
    full = sim.cast(roi=False)
    everything = RAY_GROUPS.copy()
    everything[1] = 1  # the objects' visual meshes too
    for c, dirs in enumerate(sim.rig.dirs_world):
        sel = full.camera[0] == c
        dist, geom = sim.batch.ray(sim.rig.origin[c], dirs, geomgroup=everything)
        same = full.geom[:, sel] == geom
        assert same.mean() > 0.999, same.mean()  # at most a few edge-grazing rays differ
        hit = same & (geom >= 0)
        on_obj = hit & np.isin(geom, sim.obj_vis_geom)
        assert on_obj.sum(1).min() > 30  # every env sees its object, hand around it or not
        np.testing.assert_allclose(full.depth[:, sel][hit], dist[hit], atol=1e-5)


def test_roi_cast_equals_full_frame_around_held_mesh_objects():
    sim = _shallow_grasp_sim(["005_tomato_soup_can", "006_mustard_bottle", "013_apple"])
    roi, full = sim.cast(roi=True), sim.cast(roi=False)
    assert roi.mask.shape[1] < full.mask.shape[1] / 10
    for e in range(sim.n_envs):
        key = []
        for c in (roi, full):
            sel = c.mask[e] & (c.geom[e] == sim.obj_vis_geom[e])
            order = np.lexsort((c.pixel[e, sel], c.camera[e, sel]))
            key.append(np.c_[c.camera[e, sel], c.pixel[e, sel], c.xyz[e, sel]][order])
        assert len(key[0]) > 30
        np.testing.assert_array_equal(key[0], key[1])
    # the ROI keeps the hand where it hides the object (and nothing else: fewer points)
    assert (roi.mask & ~np.isin(roi.geom, sim.obj_vis_geom)).any()
    assert roi.mask.sum() < full.mask.sum() / 10


def test_each_simulation_runs_on_its_objects_model():
    """One padded model per object: one layout, each env's object seen in its own colour."""
    from grasp_sim_node import key_states

    names = ["cube", "005_tomato_soup_can", "006_mustard_bottle", "013_apple"]
    specs = [objects.load_object(n) for n in names]
    sim = GraspSim(specs, n_envs=4)
    assert len({(m.ngeom, m.nbvh, m.nq, m.nv, m.nsensordata) for m in sim.models}) == 1
    rng = np.random.default_rng(2)
    order = [2, 0, 3, 1]  # env e holds object order[e]
    for e, i in enumerate(order):
        key_states.reset_to(sim, e, i, key_states.shallow_grasp(rng, specs[i]))
    cl = sim.cast()
    for e, i in enumerate(order):
        m = sim.batch.get_model(e)
        assert m.geom(int(sim.obj_vis_geom[i])).name == f"{scene.object_prefix(i)}_vis"
        assert m.body(scene.OBJECT_BODY).mass[0] == pytest.approx(specs[i].mass)
        seen = cl.mask[e] & (cl.geom[e] == sim.obj_vis_geom[i])
        assert seen.sum() > 30
        assert (cl.rgb[e, seen] == sim.obj_rgb[i]).all()


def test_occlusion_groups_change_no_pixel(monkeypatch):
    """Envs of different ray counts cast in several MuJoCo calls give the one call's clouds."""
    from grasp_sim_node import key_states

    names = ["cube", "005_tomato_soup_can", "006_mustard_bottle", "013_apple"]
    specs = [objects.load_object(n) for n in names]
    sim = GraspSim(specs, n_envs=9)
    rng = np.random.default_rng(4)
    for e in range(9):
        ks = key_states.shallow_grasp(rng, specs[e % 4])
        key_states.reset_to(sim, e, e % 4, ks)
    fields = ("xyz", "rgb", "mask", "geom", "camera", "pixel", "depth")
    for ids in (None, np.array([0, 2, 3, 5, 8])):
        monkeypatch.setattr(simmod, "OCCLUSION_GROUPS", 4)
        grouped = sim.cast(env_ids=ids)
        monkeypatch.setattr(simmod, "OCCLUSION_GROUPS", 1)
        one = sim.cast(env_ids=ids)
        assert len(np.unique(grouped.mask.sum(1))) > 3  # the groups differ in width
        for f in fields:
            np.testing.assert_array_equal(getattr(grouped, f), getattr(one, f), err_msg=f)
        assert (grouped.mask & ~np.isin(grouped.geom, sim.obj_vis_geom)).any()  # hand hides


def test_the_cameras_see_the_floor_the_wrist_reaches():
    """A pushed or sliding object the hand can chase stays in view: every point of the wrist's
    range from the floor to 8 cm up (an object's lower part) is in some camera's frame, and
    every point of the start area up to 15 cm in both (the paper's two views)."""
    from grasp_sim_node.cameras import CameraRig
    from grasp_sim_node.placement import AREA_X, AREA_Y
    from grasp_sim_node.scene import WRIST_RANGE

    rig = CameraRig()

    def views(x_range, y_range, z):
        x, y = np.meshgrid(np.linspace(*x_range, 61), np.linspace(*y_range, 61))
        p = np.stack([x, y, np.full_like(x, z)], -1)
        n = np.zeros(x.shape, int)
        for c, cam in enumerate(rig.cameras):
            uv, front = rig.project(c, p)
            u, v = uv[..., 0], uv[..., 1]
            n += front & (u >= 0) & (u <= cam.width - 1) & (v >= 0) & (v <= cam.height - 1)
        return n

    for z in (0.0, 0.04, 0.08):
        assert views(WRIST_RANGE[0], WRIST_RANGE[1], z).min() >= 1
    for z in (0.0, 0.08, 0.15):
        assert views(AREA_X, AREA_Y, z).min() == len(rig.cameras) == 2


def test_roi_pixels_are_exactly_those_whose_rays_enter_the_box():
    """CameraRig.roi_rays against brute force: every pixel's centre ray tested against the
    oriented box (slab method). The ROI holds every pixel whose ray enters the box, and beyond
    them only pixels on the box outline's edge (the chords are widened by 1e-6 px)."""
    from grasp_sim_node.cameras import CameraRig

    rig = CameraRig()
    rng = np.random.default_rng(7)
    e = 24
    center = np.column_stack(
        [rng.uniform(0.1, 0.6, e), rng.uniform(-0.25, 0.25, e), rng.uniform(0.02, 0.2, e)]
    )
    q = rng.normal(size=(e, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    rot = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )
    hi = rng.uniform(0.02, 0.1, (e, 3))
    lo = -rng.uniform(0.02, 0.1, (e, 3))
    extra = 0
    for cam in range(len(rig.cameras)):
        env, pix = rig.roi_rays(cam, center, rot, lo, hi)
        d = rig.dirs_world[cam]
        for k in range(e):
            o = (rig.origin[cam] - center[k]) @ rot[k]  # the box frame
            v = d @ rot[k]
            with np.errstate(divide="ignore", invalid="ignore"):
                t1, t2 = (lo[k] - o) / v, (hi[k] - o) / v
            t_in = np.nanmax(np.minimum(t1, t2), axis=1)
            t_out = np.nanmin(np.maximum(t1, t2), axis=1)
            enters = set(np.flatnonzero((t_in <= t_out) & (t_out > 0)).tolist())
            got = pix[env == k]
            assert len(got) == len(set(got.tolist()))
            assert enters <= set(got.tolist()), (cam, k)
            extra += len(set(got.tolist()) - enters)
            assert len(enters) > 0
    assert extra <= 10, extra  # 0 with this seed


def test_a_dropped_object_is_not_shaken_any_more(sim):
    """The shake force acts only while the grip holds: an object the hand never held gets at
    most one 20 ms kick and then lies on the ground, instead of flying under 12 N for 10 s."""
    sim.reset([0], [0], np.array([[0.3, 0.05]]), obj_yaw=[0.2])
    res = lift.lift_test(sim, shake=True, rng=np.random.default_rng(3))[0]
    assert res.reason == "dropped" and len(res.shake_forces) > 20, res.as_dict()
    assert -0.01 < res.clearance < lift.MIN_CLEARANCE, res.clearance
    assert np.all(sim.dist.shake == 0.0)
