"""The trial runner's definitions: secured grasp, recovery time, collision while reopening."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_learning import trial
from grasp_msgs_py import hand
from grasp_policy_node.scripted import ScriptedPolicy
from grasp_sim_node import episode, objects
from grasp_sim_node.grasp_state import secured_contacts
from grasp_sim_node.sim import ContactState


def contacts(parts: list[str]) -> ContactState:
    inner = np.zeros((1, 4), bool)
    for p in parts:
        inner[0, hand.GRASP_PARTS.index(p)] = True
    z = np.zeros(1, bool)
    return ContactState(np.zeros((1, 17)), inner, z, np.zeros(1, int), np.zeros((1, 3), bool), z, z)


@pytest.mark.parametrize(
    "parts,ok",
    [
        (["f1", "f3"], True),
        (["f2", "palm"], True),
        (["f3", "palm"], True),
        (["f1", "f2"], False),  # no opposing side
        (["f3"], False),
        (["palm"], False),
        ([], False),
    ],
)
def test_secured_contact_condition(parts, ok):
    assert secured_contacts(contacts(parts).inner_parts)[0] == ok


def test_secured_needs_0_3_s_without_interruption():
    dt = 0.04
    tr = episode.GraspTracker(1, dt)
    flags = [1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    for k, f in enumerate(flags):
        tr.update((k + 1) * dt, np.array([bool(f)]), np.array([False]))
    # the run after the gap reaches 0.3 s (8 steps of 40 ms) at step 13
    assert tr.secured_at[0] == pytest.approx(13 * dt)


def test_recovery_time_counts_from_the_failure_and_only_for_lifted_trials():
    dt = 0.04
    tr = episode.GraspTracker(1, dt, needs_failure=True)
    for k in range(10):  # a grasp before the push does not count
        tr.update((k + 1) * dt, np.array([True]), np.array([False]))
    assert np.isnan(tr.secured_at[0])
    tr.failure(0, 0.4)
    for k in range(10, 30):
        tr.update((k + 1) * dt, np.array([k >= 20]), np.array([k == 12]))
    assert tr.secured_at[0] == pytest.approx(28 * dt)
    assert tr.recovery_time(0, lifted=True) == pytest.approx(28 * dt - 0.4)
    assert tr.recovery_time(0, lifted=False) is None
    assert tr.outer[0]  # an outer contact while reopening is remembered


def test_seeds_are_a_fixed_function_of_object_task_index():
    assert trial.trial_seed("cube", "static", 3) == trial.trial_seed("cube", "static", 3)
    assert trial.trial_seed("cube", "static", 3) != trial.trial_seed("cube", "static", 4)
    assert trial.trial_seed("cube", "static", 3) == 3970085981  # stable across machines (crc32)


def test_baseline_trial_on_the_cube_is_secured_and_lifted():
    cube = objects.load_object("cube")
    res = trial.run_trials(ScriptedPolicy(2), cube, "static", [0, 1])
    assert [r.seed for r in res] == [trial.trial_seed("cube", "static", i) for i in (0, 1)]
    ok = [r for r in res if r.success]
    assert ok, [r.as_dict() for r in res]
    assert all(r.secured_at is not None for r in ok)
    assert all(r.failure_at is None and r.recovery_time is None for r in res)
    # the same trial alone gives the same result (batching does not change trials)
    alone = trial.run_trials(ScriptedPolicy(1), cube, "static", [1])[0]
    assert alone.as_dict() == res[1].as_dict()


def test_key_state_trials_have_a_failure_at_start():
    cube = objects.load_object("cube")
    res = trial.run_trials(ScriptedPolicy(1), cube, "close_fingers", [0])[0]
    assert res.failure_at == 0.0
    s = trial.summarize([res])
    assert s["n"] == 1 and s["success_rate"] == float(res.success)
    assert s["recovered_fraction"] == float(res.recovery_time is not None)
    with pytest.raises(ValueError, match="unknown task"):
        trial.run_trials(ScriptedPolicy(1), cube, "juggle", [0])


def test_summary_counts_a_clean_reopen_only_for_a_recovery_without_outer_contact():
    def res(success, recovery, outer, reopen_outer=None):
        return trial.TrialResult(
            obj="cube",
            task="close_fingers",
            index=0,
            seed=0,
            noise=False,
            test="lift",
            success=success,
            reason="ok" if success else "dropped",
            time_held=10.0,
            clearance=0.1,
            secured_at=recovery,
            failure_at=0.0,
            recovery_time=recovery,
            outer_contact=outer,
            reopen_outer_contact=outer if reopen_outer is None else reopen_outer,
            ended_early=None,
            interaction_s=8.0,
        )

    rows = [
        res(True, 1.5, False),  # recovered cleanly
        res(True, 2.0, True),  # recovered, touching with a finger's back on the way
        res(True, None, False),  # lifted, but never secured: not a recovery
        res(False, None, False),
        res(True, 1.0, True, False),
    ]  # recovered; a finger's side touched in the re-grasp
    s = trial.summarize(rows)
    assert s["success_rate"] == 0.8
    assert s["recovered_fraction"] == 0.6 and s["recovery_time_mean"] == pytest.approx(1.5)
    assert s["clean_reopen_success"] == 0.4  # rows 0 and 4
    assert s["recovered_without_any_outer_contact"] == 0.2  # row 0 only
    assert s["reopen_outer_contact_fraction"] == 0.2 and s["outer_contact_fraction"] == 0.4


def test_reopening_lasts_until_every_finger_is_open():
    dt = 0.04
    tr = episode.GraspTracker(2, dt, failure_at_start=True)
    curled, half, open_ = [1.9, 1.9, 1.9], [0.2, 0.2, 1.0], [0.1, 0.2, 0.3]
    steps = [  # (outer contact of env 0, env 1), proximal angles of env 0, env 1
        ((False, True), curled, curled),  # env 1 hits the object while reopening
        ((True, False), half, open_),  # env 0 too: finger 3 is not yet open
        ((False, True), open_, open_),  # env 1 reopened the step before: not while reopening
        ((True, False), open_, open_),  # env 0 is open now: a re-grasp contact
    ]
    for k, (outer, p0, p1) in enumerate(steps):
        tr.update((k + 1) * dt, np.zeros(2, bool), np.array(outer), np.array([p0, p1]))
    assert tr.reopen_outer.tolist() == [True, True] and tr.outer.tolist() == [True, True]
    tr2 = episode.GraspTracker(1, dt, failure_at_start=True)
    tr2.update(dt, np.zeros(1, bool), np.zeros(1, bool), np.array([open_]))  # opened at once
    tr2.update(2 * dt, np.zeros(1, bool), np.ones(1, bool), np.array([open_]))
    assert not tr2.reopen_outer[0] and tr2.outer[0]
    # no failure event yet (the reactive task before its push): nothing is a reopening
    tr3 = episode.GraspTracker(1, dt, needs_failure=True)
    tr3.update(dt, np.zeros(1, bool), np.ones(1, bool), np.array([curled]))
    assert not tr3.reopen_outer[0]
    tr3.failure(0, dt)  # the push starts one
    tr3.update(2 * dt, np.zeros(1, bool), np.ones(1, bool), np.array([curled]))
    assert tr3.reopen_outer[0]


def test_reactive_trigger_distance_is_the_key_points_to_the_object_surface():
    """grasp_sim_node.reactive.hand_object_distance (the trial runner's and the sim node's push
    trigger) equals brute force over the perception's key points and the mesh's vertices."""
    from grasp_learning.config import default_config
    from grasp_learning.env import GraspVecEnv
    from grasp_sim_node.reactive import MAX_VERTICES, hand_object_distance

    env = GraspVecEnv(
        2, default_config(), objects=[objects.load_object(n) for n in ("cube", "013_apple")], seed=4
    )
    env.reset()
    for _ in range(10):  # reach forward a little, so that the distances are of a moving hand
        env.step(np.tile([[0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]], (2, 1)))
    got = hand_object_distance(env.sim)
    for e in range(2):
        v = env.sim.object_vertices_world(e)
        step = len(v) // MAX_VERTICES + 1 if len(v) > MAX_VERTICES else 1
        want = min(np.linalg.norm(p - q) for p in env.last.keypoints[e] for q in v[::step])
        assert got[e] == pytest.approx(want, abs=1e-12)
        assert hand_object_distance(env.sim, [e])[0] == got[e]
    assert 0.0 < got.min() < 0.5
