"""The learning environment: Gymnasium API, vector == single, resets, key initial states."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from grasp_learning.config import EnvConfig
from grasp_learning.env import GraspEnv, GraspVecEnv
from grasp_msgs_py import obs_layout
from grasp_sim_node import objects


@pytest.fixture(scope="module")
def specs():
    return [objects.load_object(n) for n in ("cube", "013_apple")]


def test_check_env(specs):
    env = GraspEnv(objects=specs)
    check_env(env, skip_render_check=True)


def test_observation_layout_and_spaces(specs):
    env = GraspVecEnv(3, objects=specs, seed=4)
    obs = env.reset()
    assert obs.shape == (3, obs_layout.SIZE) and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    valid = obs[:, obs_layout.SLICES["valid"]]
    assert np.all(valid > 0)  # the object is seen at the start
    obs, rew, term, trunc, infos = env.step(np.zeros((3, 7)))
    assert set(k for k in infos[0] if k.startswith("r/")) == {
        "r/reach",
        "r/align",
        "r/enclose",
        "r/contact",
        "r/object_speed",
        "r/secured_contact",
        "r/held_still",
        "r/settled",
        "r/self_collision",
        "r/approach",
        "r/carried",
        "r/outer_contact",
        "r/reopen_outer",
        "r/toppled",
    }


def test_the_settled_terms_speed_scale_comes_from_the_config(specs, monkeypatch):
    from grasp_learning import reward

    seen = []
    terms = reward.reward_terms
    monkeypatch.setattr(reward, "reward_terms", lambda x: seen.append(x.settle_speed) or terms(x))
    env = GraspVecEnv(2, EnvConfig(settle_speed=0.3), objects=specs, seed=1)
    env.reset()
    env.step(np.zeros((2, 7)))
    assert seen == [0.3]
    assert EnvConfig().settle_speed == reward.SETTLE_SPEED


@pytest.mark.parametrize("noise,lift_s", [(0.0, 0.0), (0.01, 0.0), (0.0, 0.2)])
def test_vector_and_single_env_agree(specs, noise, lift_s):
    cfg = EnvConfig(
        p_close_fingers=0.3,
        p_shallow_grasp=0.3,
        noise_sigma=noise,
        lift_seconds=lift_s,
        episode_seconds=0.2 if lift_s else 8.0,
    )
    n = 3
    vec = GraspVecEnv(n, cfg, seed=9, objects=specs)
    singles = [GraspEnv(cfg, objects=specs, env_index=i, seed=9) for i in range(n)]
    obs_v = vec.reset()
    obs_s = [s.reset()[0] for s in singles]
    rng = np.random.default_rng(0)
    for e in range(n):
        np.testing.assert_array_equal(obs_v[e], obs_s[e])
    for _ in range(min(15, cfg.max_steps + cfg.lift_steps)):  # one episode (lift phase incl.)
        a = rng.uniform(-0.3, 0.3, (n, 7))
        obs_v, rew_v, term_v, trunc_v, _ = vec.step(a)
        for e in range(n):
            o, r, te, tr, _ = singles[e].step(a[e])
            if term_v[e] or trunc_v[e]:
                continue  # the vector env has already auto-reset this one
            np.testing.assert_array_equal(obs_v[e], o)
            assert rew_v[e] == r


def test_truncation_after_8_seconds_and_auto_reset(specs):
    cfg = EnvConfig(episode_seconds=0.2, p_close_fingers=0.0, p_shallow_grasp=0.0)
    env = GraspVecEnv(2, cfg, seed=1, objects=specs)
    env.reset()
    for _ in range(cfg.max_steps):
        obs, rew, term, trunc, infos = env.step(np.zeros((2, 7)))
    assert trunc.all() and not term.any()
    assert "terminal_observation" in infos[0] and infos[0]["episode"]["l"] == cfg.max_steps
    assert (env.steps == 0).all()


def test_lift_phase_raises_the_wrist_like_the_lift_test(specs):
    """After the interaction the wrist rises at LIFT_SPEED to LIFT_HEIGHT; an object the open
    hand never touched stays on the ground, so `carried` decays with the hand's rise."""
    from grasp_sim_node import lift

    cfg = EnvConfig(
        episode_seconds=0.2,
        lift_seconds=1.8,
        p_close_fingers=0.0,
        p_shallow_grasp=0.0,
        reward_scales={"carried": 1.0},
    )
    env = GraspVecEnv(1, cfg, seed=1, objects=specs)
    env.reset()
    z0 = env.sim.wrist_q()[0, 2]
    dt = env.sim.control_dt
    carried, rises = [], []
    for k in range(cfg.max_steps + cfg.lift_steps):
        obs, rew, term, trunc, infos = env.step(np.zeros((1, 7)))
        assert not term.any()
        if k < cfg.max_steps:
            assert infos[0]["r/carried"] == 0.0 and env.sim.wrist_q()[0, 2] == pytest.approx(z0)
        else:
            carried.append(infos[0]["r/carried"])
            rises.append(env.sim.wrist_q()[0, 2] - z0)
    assert trunc.all() and infos[0]["episode"]["l"] == cfg.max_steps + cfg.lift_steps
    assert (env.steps == 0).all() and env.sim.vz[0] == 0.0  # auto-reset: hand home, no lift
    rises = np.array(rises[:-1])  # the last step's state is the next episode's (auto-reset)
    steps_up = int(np.ceil(lift.LIFT_HEIGHT / (lift.LIFT_SPEED * dt)))
    assert rises[-1] == pytest.approx(lift.LIFT_HEIGHT, abs=3e-3)  # the servo's lag
    assert rises[steps_up // 2] == pytest.approx(lift.LIFT_SPEED * dt * steps_up / 2, abs=6e-3)
    big = rises > 0.03
    assert big.any() and max(np.array(carried[:-1])[big]) < np.exp(-2.0)


def test_lift_phase_carries_a_held_object(specs):
    """From a shallow grasp of the apple with the fingers driven closed, the apple rises with
    the hand and `carried` pays (nearly) 1 at the top."""
    cfg = EnvConfig(episode_seconds=1.0, lift_seconds=2.0, reward_scales={"carried": 1.0})
    env = GraspVecEnv(1, cfg, seed=2, objects=specs)
    env.force_start(0, obj=1, kind="shallow_grasp")
    env.reset()
    z0 = env.sim.object_com()[0, 2]
    close = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]])
    for _ in range(cfg.max_steps + cfg.lift_steps - 1):  # stop before the auto-reset
        _, _, term, _, infos = env.step(close)
        assert not term.any()
    assert env.sim.object_com()[0, 2] - z0 > 0.14
    assert infos[0]["r/carried"] > 0.9


def test_frozen_lift_phase_holds_the_last_targets_like_the_lift_test(specs):
    """With `lift_frozen` the lift phase runs the lift test's command: the finger targets of
    the last interaction step, no wrist motion but the rise, whatever the policy outputs.
    Without it, the same lift-phase actions change what happens."""
    close = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]])
    wild = np.random.default_rng(3).uniform(-1, 1, (60, 1, 7))

    def run(frozen: bool, lift_actions: np.ndarray | None):
        cfg = EnvConfig(
            episode_seconds=1.0,
            lift_seconds=2.0,
            lift_frozen=frozen,
            reward_scales={"carried": 1.0},
        )
        env = GraspVecEnv(1, cfg, seed=2, objects=specs)
        env.force_start(0, obj=1, kind="shallow_grasp")
        env.reset()
        sim = env.sim
        for _ in range(cfg.max_steps):
            env.step(close)
        ctrl_end = sim.finger_target[0].copy()
        wrist_end = sim.wrist_q()[0].copy()
        fingers, wrist, carried = [], [], []
        for k in range(cfg.lift_steps - 1):  # stop before the auto-reset
            a = close if lift_actions is None else lift_actions[k]
            _, _, term, _, infos = env.step(a)
            assert not term.any()
            fingers.append(sim.finger_target[0].copy())
            wrist.append(sim.wrist_q()[0].copy())
            carried.append(infos[0]["r/carried"])
        return ctrl_end, wrist_end, np.array(fingers), np.array(wrist), sim.qpos[0].copy(), carried

    ctrl_end, wrist_end, fingers, wrist, qpos, carried = run(True, wild)
    np.testing.assert_array_equal(fingers, np.broadcast_to(ctrl_end, fingers.shape))
    # x, y and yaw stay where the interaction left them, up to the velocity servo's give
    # (the rate-limited fingers may still be closing on the apple when the lift begins)
    np.testing.assert_allclose(
        wrist[:, [0, 1, 3]], np.broadcast_to(wrist_end[[0, 1, 3]], (len(wrist), 3)), atol=1e-2
    )
    assert carried[-1] > 0.9  # the closed grasp of the apple comes along
    _, _, _, _, qpos_zero, _ = run(True, None)
    np.testing.assert_array_equal(qpos, qpos_zero)  # the lift-phase actions are ignored
    _, _, fingers_acting, _, qpos_acting, _ = run(False, wild)
    assert not np.allclose(fingers_acting, fingers) and not np.allclose(qpos_acting, qpos)


def test_outer_contact_term_follows_the_back_surface_contacts(specs):
    """Reopening naively from the close-fingers start hits the object with the finger backs:
    the term is -1 on exactly the steps with an outer-surface contact."""
    cfg = EnvConfig(reward_scales={"outer_contact": 1.0})
    env = GraspVecEnv(1, cfg, seed=1, objects=specs)
    env.force_start(0, obj=0, kind="close_fingers")
    env.reset()
    seen = []
    for _ in range(25):
        _, _, term, _, infos = env.step(np.zeros((1, 7)))
        assert not term.any()
        outer = bool(env.last_contacts.outer[0])
        assert infos[0]["r/outer_contact"] == (-1.0 if outer else 0.0)
        seen.append(outer)
    assert any(seen)


def test_reopen_outer_term_is_the_trial_runners_reopening_collision(specs):
    """The env's reopening phase is the trial runner's (`episode.GraspTracker`, which the gate's
    clean reopen reads): from a key start until every proximal joint is below 0.5 rad. The
    term is -1 on the phase's steps with an outer-surface contact and 0 after it; a normal
    start has no phase."""
    from grasp_sim_node.episode import PROX, GraspTracker

    cfg = EnvConfig(reward_scales={"outer_contact": 1.0, "reopen_outer": 1.0})
    env = GraspVecEnv(2, cfg, seed=1, objects=specs)
    env.force_start(0, obj=0, kind="close_fingers")
    env.force_start(1, obj=0, kind="normal", motion="static")
    env.reset()
    assert env.reopening.tolist() == [True, False]
    track = GraspTracker(1, env.sim.control_dt, failure_at_start=True)
    paid, phase = 0, []
    for _ in range(25):
        _, _, _, _, infos = env.step(np.zeros((2, 7)))
        c = env.last_contacts
        was = bool(track.reopening[0])
        track.update(0.0, np.zeros(1, bool), c.outer[:1], env.sim.finger_q()[:1, PROX])
        want = -1.0 if (c.outer[0] and was) else 0.0
        assert infos[0]["r/reopen_outer"] == want
        assert infos[1]["r/reopen_outer"] == 0.0
        assert env.reopening[0] == track.reopening[0]
        paid += want < 0
        phase.append(was)
    assert paid and bool(track.reopen_outer[0])  # the naive reopening hits the object
    assert phase[0] and not phase[-1]  # ... and the hand does reopen


def test_toppled_term_counts_an_object_knocked_over_not_one_started_lying():
    """A tall object pushed away from the still hand falls: the term turns -1 once it has
    tipped past 45 deg from its start and stays so; a lying start is measured from lying."""
    tall = [objects.scale_object(objects.load_object("cube"), (1.0, 1.0, 3.0))]
    cfg = EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0, reward_scales={"toppled": 1.0})
    env = GraspVecEnv(2, cfg, seed=3, objects=tall)
    env.reset()
    for _ in range(3):
        _, rew, _, _, infos = env.step(np.zeros((2, 7)))
        assert [i["r/toppled"] for i in infos] == [0.0, 0.0]
    pos, _ = env.sim.object_pose()
    away = pos[0, :2] - env.sim.palm_pose()[1][0, :2]
    env.sim.push(np.array([0]), np.append(1.5 * away / np.linalg.norm(away), 0.0))
    seen = []
    for _ in range(40):
        _, _, _, _, infos = env.step(np.zeros((2, 7)))
        seen.append([i["r/toppled"] for i in infos])
    assert seen[-1] == [-1.0, 0.0] and [-1.0, 0.0] in seen[:-1]
    lying = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0, p_lying=1.0), seed=5)
    lying.reset()
    for _ in range(5):
        assert lying.step(np.zeros((1, 7)))[4][0]["r/toppled"] == 0.0


def test_zero_action_is_an_open_hand(specs):
    cfg = EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0)
    env = GraspVecEnv(1, cfg, seed=2, objects=specs)
    env.reset()
    for _ in range(10):
        env.step(np.zeros((1, 7)))
    assert np.abs(env.sim.finger_q()).max() < 0.05
    assert not env.last_contacts.self_collision.any()


def test_key_initial_states(specs):
    env = GraspVecEnv(2, objects=specs, seed=3)
    env.force_start(0, obj=0, kind="shallow_grasp")
    env.force_start(1, obj=1, kind="close_fingers")
    env.reset()
    c = env.sim.contacts()
    # shallow grasp: held by the distal links only
    names = [g.name for g in __import__("grasp_sim_node.scene").scene.HAND_GEOMS]
    touching = {names[i] for i in np.flatnonzero(c.geom_counts[0])}
    assert touching and all("dist" in n for n in touching)
    # close fingers: curled, nothing touched yet, object in front of the fingers
    q = env.sim.finger_q()[1]
    assert q[1] > np.radians(100) and not c.geom_counts[1].any()
    assert env.starts[0].kind == "shallow_grasp" and env.starts[1].kind == "close_fingers"


def test_key_starts_hand_over_the_held_pose_to_the_policy(specs):
    """The action filter starts at the pose the key start holds: a policy that repeats that
    command keeps the fingers curled (it is the policy, not the filter's reset, that reopens
    them), while the zero action opens them."""
    from grasp_msgs_py import actions
    from grasp_sim_node import key_states

    def first_steps(kind: str, hold: bool, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
        env = GraspVecEnv(1, objects=specs, seed=3)
        env.force_start(0, obj=1, kind=kind)
        env.reset()
        q0 = env.sim.finger_q()[0].copy()
        a = env.filter.lowpass.state.copy() if hold else np.zeros((1, 7))
        for _ in range(n):
            env.step(a)
        return q0, env.sim.finger_q()[0]

    i = [1, 4, 6]  # the three proximal joints
    scale = actions.ActionScale()
    f3_max = scale.f3_max
    top = np.array([scale.prox_max, scale.prox_max, f3_max])  # the action range's ends
    q0, q = first_steps("close_fingers", hold=True)
    assert (q[i] > np.minimum(q0[i], top) - np.radians(5)).all()  # finger 3 to its range's end
    # a shallow grasp closes finger 3 on a target beyond its action range: its grip loosens when
    # the policy takes over and fingers 1 and 2 push the object into it; they do not open
    q0, q = first_steps("shallow_grasp", hold=True)
    assert (q[i[:2]] > q0[i[:2]] - np.radians(5)).all()
    q0, q = first_steps("close_fingers", hold=False)
    assert (q[i] < q0[i] - np.radians(30)).all()
    # the filter's start is the held targets, normalised (finger 3 clipped to its range)
    rng = np.random.default_rng(0)
    ks = key_states.close_fingers(rng, specs[1])
    held = actions.to_normalised(np.zeros(3), key_states.hold_targets(ks))
    _, f = actions.to_physical(held)
    want = key_states.hold_targets(ks)
    want[3] = min(want[3], f3_max)
    np.testing.assert_allclose(f, want)


@pytest.mark.parametrize("privileged", [False, True])
def test_parallel_workers_give_the_same_episodes(privileged):
    from grasp_learning.parallel_env import ParallelVecEnv

    cfg = EnvConfig(objects=("cube", "013_apple"), privileged_state=privileged)
    par = ParallelVecEnv(2, cfg, seed=6, n_workers=2)
    try:
        one = GraspVecEnv(2, cfg, seed=6)
        assert par.observation_space.shape == one.observation_space.shape
        np.testing.assert_array_equal(par.reset(), one.reset())
        a = np.random.default_rng(1).uniform(-0.3, 0.3, (2, 7))
        for _ in range(3):
            p, q = par.step(a), one.step(a)
            np.testing.assert_array_equal(p[0], q[0])
            np.testing.assert_array_equal(p[1], q[1])
        with pytest.raises(ValueError, match="seed"):
            par.seed(7)
    finally:
        par.close()


def test_training_push_fires_once_when_the_hand_comes_near(specs):
    """p_push: a normal static episode's object gets the reactive task's push (REACTIVE_SPEED,
    horizontal) at the first step whose hand is within REACTIVE_DISTANCE, once; forced starts
    (the trial runner's) and p_push 0 draw no push and keep their random streams."""
    from grasp_msgs_py.services import REACTIVE_DISTANCE, REACTIVE_SPEED
    from grasp_policy_node.scripted import ScriptedPolicy
    from grasp_sim_node.reactive import hand_object_distance

    cfg = EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0, p_push=1.0)
    env = GraspVecEnv(2, cfg, seed=5, objects=specs[:1])
    obs = env.reset()
    assert np.isfinite(env.push_armed).all()
    assert np.linalg.norm(env.push_armed, axis=1) == pytest.approx([REACTIVE_SPEED] * 2)
    assert (env.push_armed[:, 2] == 0.0).all()
    policy = ScriptedPolicy(2)
    pushed_at = [None, None]
    for k in range(150):
        before = env.sim.object_vel()[:, :3].copy()
        armed = np.isfinite(env.push_armed[:, 0])
        obs, *_ = env.advance(policy(obs))
        near = hand_object_distance(env.sim) < REACTIVE_DISTANCE
        assert not (armed & near & np.isfinite(env.push_armed[:, 0])).any()  # fires at once
        for e in range(2):
            if armed[e] and not np.isfinite(env.push_armed[e, 0]):
                pushed_at[e] = k
                jump = env.sim.object_vel()[e, :3] - before[e]
                assert np.linalg.norm(jump[:2]) > 0.5 * REACTIVE_SPEED, jump
                assert env.reopening[e]  # the trial runner's failure event: a reopening phase
        if all(p is not None for p in pushed_at):
            break
    assert all(p is not None for p in pushed_at), "the hand never came near"
    # the trial runner's forced starts and a config without pushes draw none, same streams
    plain = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0), seed=5)
    pushy = GraspVecEnv(1, cfg, seed=5)
    for e in (plain, pushy):
        e.force_start(0, obj=0, kind="normal", motion="static")
    np.testing.assert_array_equal(plain.reset(), pushy.reset())
    assert not np.isfinite(pushy.push_armed).any()


def test_lying_starts_put_the_objects_on_their_side_and_they_stay_there():
    """p_lying: normal static episodes start with the object on its side (its z axis
    horizontal), resting on the ground, and it stays lying while the hand is still; the key
    starts stand upright; forced starts (the trial runner's) and p_lying 0 keep their random
    streams and stand upright."""
    from grasp_sim_node.sim import quat_to_mat

    tall = [objects.load_object(n) for n in ("006_mustard_bottle", "cube@1.2x1.2x2.6")]
    cfg = EnvConfig(p_close_fingers=0.5, p_shallow_grasp=0.0, p_lying=1.0)
    env = GraspVecEnv(6, cfg, seed=3, objects=tall)
    env.reset()
    up = quat_to_mat(env.sim.object_pose()[1])[:, 2, 2]  # z of the body's z axis
    normal = np.array([s.kind == "normal" for s in env.starts])
    assert normal.any() and (~normal).any()
    np.testing.assert_allclose(up[normal], 0.0, atol=1e-9)
    np.testing.assert_allclose(up[~normal], 1.0, atol=1e-9)
    for _ in range(25):  # 1 s with the hand open and still
        env.advance(np.zeros((6, 7)))
    up = quat_to_mat(env.sim.object_pose()[1])[:, 2, 2]
    assert (np.abs(up[normal]) < 0.1).all()
    for e in np.flatnonzero(normal):
        assert env.sim.object_vertices_world(int(e))[:, 2].min() > -2e-3  # on, not in, the ground
    plain = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0), seed=5)
    lying = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0, p_lying=1.0), seed=5)
    for e in (plain, lying):
        e.force_start(0, obj=0, kind="normal", motion="static")
    np.testing.assert_array_equal(plain.reset(), lying.reset())
    assert lying.draw_start(0)[1].tip is not None  # unforced: lying


def test_training_shake_acts_only_at_the_top_of_the_lift_phase(specs, monkeypatch):
    """p_shake: from the step the wrist reaches LIFT_HEIGHT in the lift phase, SHAKE_FORCE N
    acts on the object's centre of mass, redrawn every shake_steps steps while the grip holds
    (the lift test's rule); none before the top, none in an episode that does not shake, none
    once the grip is lost, and the auto-reset clears it. Forced starts (the trial runner's)
    and p_shake 0 draw no shake and keep their random streams."""
    from grasp_learning.env import shake_steps
    from grasp_msgs_py.services import SHAKE_FORCE
    from grasp_sim_node import lift

    cfg = EnvConfig(
        episode_seconds=0.2, lift_seconds=2.8, p_close_fingers=0.0, p_shallow_grasp=0.0, p_shake=1
    )
    env = GraspVecEnv(2, cfg, seed=4, objects=specs)
    env.force_start(1, obj=0, kind="normal", motion="static")  # forced: no shake
    env.reset()
    assert env.shaking.tolist() == [True, False]
    dt = env.sim.control_dt
    top = int(np.ceil(lift.LIFT_HEIGHT / (lift.LIFT_SPEED * dt) - 1e-9))
    first = cfg.max_steps + top  # the step index (from 0) of the first step at the top
    drop = first + 2 * shake_steps(dt) + 1  # the grip is lost after this step
    n_steps = cfg.max_steps + cfg.lift_steps - 1  # stop before the auto-reset
    assert drop + shake_steps(dt) < n_steps  # a redraw would come after the drop
    real, step = env.sim.contacts, [0]

    def contacts():  # the zero action holds nothing: the test says when the grip holds
        c = real()
        c.links[:] = lift.MIN_LINKS if step[0] <= drop else 0
        return c

    monkeypatch.setattr(env.sim, "contacts", contacts)
    forces = []
    for step[0] in range(n_steps):
        env.step(np.zeros((2, 7)))
        forces.append(env.sim.dist.shake.copy())
    forces = np.array(forces)
    assert not forces[:first].any() and not forces[:, 1].any()
    held = forces[first : drop + 1, 0]
    assert np.linalg.norm(held, axis=1) == pytest.approx(SHAKE_FORCE)
    changed = np.flatnonzero((np.diff(held, axis=0) != 0).any(1)) + 1
    assert changed.tolist() == list(range(shake_steps(dt), len(held), shake_steps(dt)))
    assert not forces[drop + 1 :].any() and not env.shaking[0]
    monkeypatch.undo()
    env.step(np.zeros((2, 7)))  # the episode ends: auto-reset
    assert not env.sim.dist.shake.any()
    plain = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0), seed=5)
    shaky = GraspVecEnv(1, EnvConfig(p_close_fingers=0.0, p_shallow_grasp=0.0, p_shake=1.0), 5)
    for e in (plain, shaky):
        e.force_start(0, obj=0, kind="normal", motion="static")
    np.testing.assert_array_equal(plain.reset(), shaky.reset())
    assert not shaky.shaking.any()
    plain.set_env_values({"p_shake": 1.0})  # a schedule's value (env.p_shake) from the next reset
    plain.reset()
    assert plain.shaking.all()
    with pytest.raises(ValueError, match="p_shake"):
        EnvConfig(p_shake=1.5).validate()


def test_extra_objects_are_drawn_only_in_their_share_of_the_episodes():
    """extra_objects load with the objects but are drawn in p_extra_objects of the episodes
    (schedulable as env.p_extra_objects); at 0 the draws equal a run without extras, and
    objects given to the env (the trial runner's one) replace both lists."""
    plain = GraspVecEnv(1, EnvConfig(objects=("cube",)), seed=3)
    cfg = EnvConfig.from_dict({"objects": ["cube"], "extra_objects": ["013_apple", "cube@1.25"]})
    env = GraspVecEnv(1, cfg, seed=3)
    assert [s.name for s in env.specs] == ["cube", "013_apple", "cube@1.25"]
    for _ in range(20):
        a, b = plain.draw_start(0), env.draw_start(0)
        assert a[0] == b[0] and a[0].obj == 0
        np.testing.assert_array_equal(a[1].obj_xy, b[1].obj_xy)
    env.set_env_values({"p_extra_objects": 1.0})
    assert {env.draw_start(0)[0].obj for _ in range(30)} == {1, 2}
    env.set_env_values({"p_extra_objects": 0.5})
    assert {env.draw_start(0)[0].obj for _ in range(40)} == {0, 1, 2}
    env.force_start(0, obj=0)
    assert env.draw_start(0)[0].obj == 0
    cfg.p_extra_objects = 1.0
    one = GraspVecEnv(1, cfg, objects=plain.specs)
    assert len(one.specs) == 1 and {one.draw_start(0)[0].obj for _ in range(10)} == {0}
    with pytest.raises(ValueError, match="p_extra_objects"):
        EnvConfig(p_extra_objects=0.5).validate()
