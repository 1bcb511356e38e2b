"""Each reward term (paper Eq. 2-6) on hand-built configurations with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_learning import reward
from grasp_learning.config import PAPER_REWARD_SCALES, EnvConfig
from grasp_msgs_py import hand

K = hand.N_KEYPOINTS


def inputs(e: int = 1, **over) -> reward.RewardInputs:
    rng = np.random.default_rng(0)
    base = dict(
        d=np.full((e, K), 0.1),
        v=np.tile([1.0, 0.0, 0.0], (e, K, 1)),
        normals=np.tile([1.0, 0.0, 0.0], (e, K, 1)),
        keypoints=rng.uniform(-0.05, 0.05, (e, K, 3)),
        dense=rng.uniform(-0.01, 0.01, (e, 50, 3)),
        dense_mask=np.ones((e, 50), bool),
        tau=np.zeros((e, 4)),
        motor_qdot=np.zeros((e, 4)),
        finger_contact=np.zeros((e, 3), bool),
        object_vel=np.zeros((e, 3)),
        secured_contacts=np.zeros(e, bool),
        self_collision=np.zeros(e, bool),
    )
    base.update(over)
    return reward.RewardInputs(**base)


def cube_keypoints(half: float = 0.05) -> np.ndarray:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    mids = (
        np.array(
            [
                [0, 0, 1],
                [0, 0, -1],
                [0, 1, 0],
                [0, -1, 0],
                [1, 0, 0],
                [-1, 0, 0],
                [0.5, 0.5, 1],
                [-0.5, -0.5, -1],
            ]
        )
        * half
    )
    return np.concatenate([corners, mids])[None]


def test_r1_reach_is_exp_of_minus_summed_distances():
    d = np.linspace(0.0, 0.03, K)[None]
    t = reward.reward_terms(inputs(d=d))
    assert t["reach"][0] == pytest.approx(np.exp(-d.sum()))
    assert reward.reward_terms(inputs(d=np.zeros((1, K))))["reach"][0] == pytest.approx(1.0)


def test_r2_align_is_one_for_aligned_and_minus_one_for_opposed():
    assert reward.reward_terms(inputs())["align"][0] == pytest.approx(1.0)
    opposed = np.tile([-1.0, 0.0, 0.0], (1, K, 1))
    assert reward.reward_terms(inputs(v=opposed))["align"][0] == pytest.approx(-1.0)
    half = np.tile([1.0, 0.0, 0.0], (1, K, 1))
    half[0, K // 2 :] = [0.0, 1.0, 0.0]
    assert reward.reward_terms(inputs(v=half))["align"][0] == pytest.approx(0.5)


def test_r3_enclose_inside_and_outside_the_hull():
    kp = cube_keypoints()
    inside = np.random.default_rng(1).uniform(-0.04, 0.04, (1, 100, 3))
    outside = inside + np.array([0.2, 0.0, 0.0])
    mask = np.ones((1, 100), bool)
    assert reward.reward_terms(inputs(keypoints=kp, dense=inside, dense_mask=mask))["enclose"][
        0
    ] == pytest.approx(1.0)
    assert reward.reward_terms(inputs(keypoints=kp, dense=outside, dense_mask=mask))["enclose"][
        0
    ] == pytest.approx(0.0)
    both = np.concatenate([inside[:, :30], outside[:, :70]], axis=1)
    assert reward.reward_terms(inputs(keypoints=kp, dense=both, dense_mask=mask))["enclose"][
        0
    ] == pytest.approx(0.3)
    # padding rows are ignored; no object point at all gives 0
    mask2 = mask.copy()
    mask2[0, 30:] = False
    assert reward.reward_terms(inputs(keypoints=kp, dense=both, dense_mask=mask2))["enclose"][
        0
    ] == pytest.approx(1.0)
    empty = np.zeros((1, 100), bool)
    assert (
        reward.reward_terms(inputs(keypoints=kp, dense=both, dense_mask=empty))["enclose"][0] == 0.0
    )


def test_r3_coplanar_keypoints_do_not_crash():
    kp = cube_keypoints()
    kp[..., 2] = 0.0  # an open, flat hand
    t = reward.reward_terms(inputs(keypoints=kp))
    # a flat hand has no volume: it encloses nothing, not even the object points (z within
    # +-1 cm) that lie inside its outline
    assert t["enclose"][0] == 0.0


def test_r4_contact_counts_only_touching_fingers_and_closing_torque():
    tau = np.array([[0.0, *hand.TAU_MAX[1:]]])
    # full torque at rest but touching nothing: squeezing air earns nothing
    assert reward.reward_terms(inputs(tau=tau))["contact"][0] == 0.0
    touching = np.array([[True, False, False]])
    assert reward.reward_terms(inputs(tau=tau, finger_contact=touching))["contact"][
        0
    ] == pytest.approx(1.0 / 3.0)
    all3 = np.ones((1, 3), bool)
    assert reward.reward_terms(inputs(tau=tau, finger_contact=all3))["contact"][0] == (
        pytest.approx(1.0)
    )
    # moving at qdot_max: exp(-1)
    qdot = np.array([[0.0, *hand.QDOT_MAX[1:]]])
    t = reward.reward_terms(inputs(tau=tau, finger_contact=all3, motor_qdot=qdot))
    assert t["contact"][0] == pytest.approx(np.exp(-1.0))
    # an opening torque does not count
    assert reward.reward_terms(inputs(tau=-tau, finger_contact=all3))["contact"][0] == 0.0


def test_r5_object_speed_is_zero_at_rest_and_negative_moving():
    assert reward.reward_terms(inputs())["object_speed"][0] == 0.0
    v = np.array([[0.3, 0.4, 0.0]])
    assert reward.reward_terms(inputs(object_vel=v))["object_speed"][0] == (
        pytest.approx(np.exp(-0.5) - 1.0)
    )


def test_carried_pays_for_an_object_that_rises_with_the_hand():
    assert reward.reward_terms(inputs())["carried"][0] == 0.0  # no lift phase
    hand_rise = np.array([0.05, 0.05, 0.05, 0.005, np.nan])
    object_rise = np.array([0.05, 0.04, 0.0, 0.005, np.nan])
    t = reward.reward_terms(inputs(5, hand_rise=hand_rise, object_rise=object_rise))["carried"]
    np.testing.assert_allclose(t, [1.0, np.exp(-1.0), np.exp(-5.0), 0.0, 0.0])
    # an object that rises faster than the hand (tossed) is not paid more than a carried one
    up = reward.carried(np.array([0.02]), np.array([0.03]))
    assert up[0] == 1.0
    # ... and one that left the hand (fewer links than the lift test's hold) is not carried
    held = np.array([True, False, True, True, True])
    t = reward.reward_terms(inputs(5, hand_rise=hand_rise, object_rise=object_rise, held=held))
    np.testing.assert_allclose(t["carried"], [1.0, 0.0, np.exp(-5.0), 0.0, 0.0])


def test_outer_contact_is_minus_one_while_a_back_surface_touches():
    assert reward.reward_terms(inputs(3))["outer_contact"].tolist() == [0.0, 0.0, 0.0]
    t = reward.reward_terms(inputs(3, outer_contact=np.array([True, False, True])))
    assert t["outer_contact"].tolist() == [-1.0, 0.0, -1.0]


def test_reopen_outer_counts_back_surface_contacts_only_while_the_hand_reopens():
    outer = np.array([True, False, True, True])
    assert reward.reward_terms(inputs(4, outer_contact=outer))["reopen_outer"].tolist() == [0.0] * 4
    reopening = np.array([True, True, False, True])
    t = reward.reward_terms(inputs(4, outer_contact=outer, reopening=reopening))
    assert t["reopen_outer"].tolist() == [-1.0, 0.0, 0.0, -1.0]
    assert t["outer_contact"].tolist() == [-1.0, 0.0, -1.0, -1.0]


def test_toppled_is_minus_one_while_the_object_lies_knocked_over_and_not_held():
    assert reward.reward_terms(inputs(3))["toppled"].tolist() == [0.0, 0.0, 0.0]  # no tilt given
    tilt = np.radians([0.0, 44.0, 46.0, 90.0, 90.0])
    held = np.array([False, False, False, False, True])
    t = reward.reward_terms(inputs(5, tilt=tilt, held=held))["toppled"]
    assert t.tolist() == [0.0, 0.0, -1.0, -1.0, 0.0]  # past 45 deg, unless the hand holds it
    assert reward.toppled(tilt, None).tolist() == [0.0, 0.0, -1.0, -1.0, -1.0]


def test_held_still_pays_a_secured_grip_by_how_still_the_object_is_in_the_hand():
    assert reward.reward_terms(inputs(3))["held_still"].tolist() == [0.0, 0.0, 0.0]
    x = inputs(
        3, secured_contacts=np.array([True, True, False]), relative_speed=np.array([0.0, 0.01, 0.0])
    )
    assert reward.reward_terms(x)["held_still"] == pytest.approx([1.0, np.exp(-1.0), 0.0])


def test_settled_pays_a_secured_grip_on_an_object_at_rest_not_a_dragged_one():
    x = inputs(
        3,
        secured_contacts=np.array([True, True, False]),
        object_vel=np.array([[0.0, 0.0, 0.0], [0.03, 0.04, 0.0], [0.0, 0.0, 0.0]]),
    )
    assert reward.reward_terms(x)["settled"] == pytest.approx([1.0, np.exp(-1.0), 0.0])
    x.settle_speed = 0.5  # a broader scale (EnvConfig.settle_speed): a dragged grip pays more
    assert reward.reward_terms(x)["settled"] == pytest.approx([1.0, np.exp(-0.1), 0.0])


def test_total_uses_the_paper_weights_and_terms_switch_off():
    x = inputs(d=np.zeros((1, K)), object_vel=np.array([[1.0, 0.0, 0.0]]))
    t = reward.reward_terms(x)
    total = reward.total_reward(t, PAPER_REWARD_SCALES)
    expected = sum(w * t[k][0] for k, w in PAPER_REWARD_SCALES.items())
    assert total[0] == pytest.approx(expected)
    assert PAPER_REWARD_SCALES == {
        "reach": 2.0,
        "align": 1.0,
        "enclose": 1.0,
        "contact": 2.0,
        "object_speed": 0.3,
    }
    no_r1 = {**PAPER_REWARD_SCALES, "reach": 0.0}
    assert reward.total_reward(t, no_r1)[0] == pytest.approx(expected - 2.0 * t["reach"][0])


def test_default_config_is_the_paper_reward_with_extras_off():
    cfg = EnvConfig()
    for k, w in PAPER_REWARD_SCALES.items():
        assert cfg.reward_scales[k] == w
    assert cfg.reward_scales["secured_contact"] == 0.0
    assert cfg.reward_scales["held_still"] == 0.0
    assert cfg.reward_scales["self_collision"] == 0.0
    assert cfg.reward_scales["approach"] == 0.0
    assert cfg.reward_scales["carried"] == 0.0 and cfg.lift_seconds == 0.0
    assert cfg.reward_scales["outer_contact"] == 0.0 and not cfg.lift_frozen
    with pytest.raises(ValueError, match="unknown reward terms"):
        EnvConfig.from_dict({"reward_scales": {"r9": 1.0}})
    with pytest.raises(ValueError, match="unknown environment config keys"):
        EnvConfig.from_dict({"episode_secs": 8})


def _qhull_fraction(kp: np.ndarray, dense: np.ndarray, mask: np.ndarray) -> float:
    """The reference: Qhull's hull (joggled) and every seen point tested against its facets."""
    from scipy.spatial import ConvexHull

    eq = ConvexHull(kp, qhull_options="QJ").equations
    inside = (dense[mask] @ eq[:, :3].T + eq[:, 3] <= reward.HULL_TOL).all(1)
    return inside.sum() / mask.sum()


def test_r3_equals_qhull_on_random_hands_and_clouds():
    """The batched brute-force hull gives Qhull's fraction (random point sets)."""
    rng = np.random.default_rng(3)
    kp = rng.normal(0.0, 0.03, (40, 16, 3)) + rng.normal(0.0, 0.05, (40, 1, 3))
    kp[::2, :, 0] += 0.3  # every other hand away from the object
    dense = rng.normal(0.0, 0.04, (40, 200, 3))
    mask = rng.uniform(size=(40, 200)) < 0.8
    got = reward.enclosed_fraction(kp, dense, mask)
    for e in range(40):
        assert got[e] == pytest.approx(_qhull_fraction(kp[e], dense[e], mask[e]), abs=1e-12)
    assert (got > 0).sum() > 5 and (got == 0).sum() > 5  # both cases occur


def test_r3_equals_qhull_on_the_hands_key_points():
    """Real key-point sets (coplanar palm points, fingers at random angles) around clouds
    that fill the hand: the same fractions as Qhull's hull."""
    from grasp_msgs_py import hand

    rng = np.random.default_rng(5)
    n = 30
    lo, hi = np.array([hand.JOINT_RANGES[j] for j in hand.FINGER_JOINTS]).T
    q = rng.uniform(lo, hi, (n, len(lo)))
    kp, _ = hand.keypoints_palm(q)  # (n, 16, 3) palm frame
    centre = kp.mean(1, keepdims=True)
    dense = centre + rng.normal(0.0, 0.03, (n, 300, 3))
    mask = rng.uniform(size=(n, 300)) < 0.9
    got = reward.enclosed_fraction(kp, dense, mask)
    for e in range(n):
        assert got[e] == pytest.approx(_qhull_fraction(kp[e], dense[e], mask[e]), abs=1e-12)
    assert (got > 0.05).sum() > n // 2


def test_r3_is_zero_for_coplanar_key_points():
    """A flat hand holds no volume: points in its plane are not enclosed."""
    rng = np.random.default_rng(0)
    kp = np.zeros((1, 16, 3))
    kp[0, :, :2] = rng.uniform(-0.05, 0.05, (16, 2))
    dense = np.zeros((1, 50, 3))
    dense[0, :, :2] = rng.uniform(-0.01, 0.01, (50, 2))
    assert reward.enclosed_fraction(kp, dense, np.ones((1, 50), bool))[0] == 0.0
