"""The shared episode core (grasp_sim_node.episode): the learning env, the trial runner and
sim_node start, track and disturb their episodes the same way."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from grasp_learning import trial
from grasp_learning.config import default_config
from grasp_learning.env import GraspVecEnv
from grasp_learning.evaluate import load_env_config, make_policy
from grasp_msgs_py import services
from grasp_policy_node.policy import read_card
from grasp_sim_node import episode, objects
from grasp_sim_node.sim import GraspSim

MODEL = str(Path(__file__).resolve().parents[1] / "models" / "ppo_grasp")


@pytest.fixture(scope="module")
def cube():
    return objects.load_object("cube")


def _info(spec) -> dict:
    return {"object": episode.object_description(spec)}


@pytest.mark.parametrize(
    "kind,motion",
    [
        (services.NORMAL, services.STATIC),
        (services.NORMAL, services.SLIDE),
        (services.NORMAL, services.CARRIED),
        (services.CLOSE_FINGERS, services.STATIC),
        (services.SHALLOW_GRASP, services.STATIC),
    ],
)
def test_a_drawn_start_puts_a_simulator_where_the_env_reset_puts_it(cube, kind, motion):
    """sim_node's reset (draw_start + apply_start on its own GraspSim) and the learning env's
    reset of the same random stream give the same state and the same action-filter start."""
    env = GraspVecEnv(1, default_config(), objects=[cube])
    env.rngs[0] = np.random.default_rng(7)
    env.force_start(0, obj=0, kind=kind, motion=motion)
    env.reset()
    sim = GraspSim([cube], n_envs=1)
    rng = np.random.default_rng(7)
    rng.integers(1), rng.uniform(), rng.uniform()  # the env draws object, kind, motion first
    start = episode.draw_start(rng, cube, kind, motion)
    f0 = episode.apply_start(sim, 0, 0, start)
    np.testing.assert_array_equal(sim.qpos[0], env.sim.qpos[0])
    np.testing.assert_array_equal(sim.qvel[0], env.sim.qvel[0])
    np.testing.assert_array_equal(f0, env.filter.lowpass.state[0])
    assert (start.key is not None) == (kind != services.NORMAL)
    assert (np.abs(f0) > 0).any() == (kind != services.NORMAL)  # a key start holds its pose
    d = start.as_dict()
    assert (d["velocity"] is None) == (motion == services.STATIC)


def test_a_request_replaces_the_drawn_pose_and_keeps_the_motion(cube):
    start = episode.draw_start(np.random.default_rng(3), cube, services.NORMAL, services.CARRIED)
    got = episode.with_request(start, 0.3, -0.1, 1.0, [0.1, 0.0])
    assert got.obj_xy.tolist() == [0.3, -0.1] and got.obj_yaw == 1.0
    assert got.carried_vel.tolist() == [0.1, 0.0] and got.obj_vel is None
    same = episode.with_request(start, None, None, None, None)
    np.testing.assert_array_equal(same.obj_xy, start.obj_xy)
    np.testing.assert_array_equal(same.carried_vel, start.carried_vel)
    static = episode.draw_start(np.random.default_rng(3), cube, services.NORMAL, services.STATIC)
    assert episode.with_request(static, None, None, None, [0.2, 0.0]).velocity is None


@pytest.mark.parametrize(
    "task,index", [pytest.param("static", 1, marks=pytest.mark.slow), ("close_fingers", 0)]
)
def test_the_node_episode_tracks_the_grasp_as_the_trial_runner_does(cube, task, index):
    """An Episode reading the trial runner's simulator after every control step reports the
    trial's secured grasp, failure, recovery and reopening contacts (one tracker)."""
    eps: list[episode.Episode] = []

    def on_step(k, env, act):
        if not eps:
            kind = task if task in services.KEY_STARTS else services.NORMAL
            start = episode.Start(kind, services.STATIC, np.zeros(2), 0.0)
            eps.append(episode.Episode(env.sim, 1, start, _info(cube)))
        eps[0].update((k + 1) * env.sim.control_dt)

    cfg = load_env_config(None, read_card(MODEL))
    res = trial.run_trials(
        make_policy("learned", MODEL, cfg)(1), cube, task, [index], config=cfg, on_step=on_step
    )[0]
    ep = eps[0]
    out = ep.tracker.outcome(0, res.success)
    assert out == {
        k: getattr(res, k)
        for k in ("secured_at", "failure_at", "recovery_time", "outer_contact")
        + ("reopen_outer_contact",)
    }
    assert ep.first_contact_at == res.first_contact_at
    assert res.secured_at is not None  # the shipped policy secures these: a real check
    assert (res.failure_at == 0.0) == (task == "close_fingers")


def test_a_disturbance_is_a_failure_event_and_an_armed_push_fires_once(cube):
    sim = GraspSim([cube], n_envs=1)
    start = episode.draw_start(np.random.default_rng(0), cube, services.NORMAL, services.STATIC)
    episode.apply_start(sim, 0, 0, start)
    ep = episode.Episode(sim, 1, start, _info(cube))
    ep.tracker.secured_at[0], ep.tracker.hold[0] = 0.5, 1.0
    v0 = sim.object_vel()[0, :2].copy()
    out = ep.disturb(services.DisturbRequest(kind="push", vector=[0.0, 0.5, 0.0]), 1.0)
    assert out["t"] == 1.0 and out["mass"] == pytest.approx(cube.mass)
    assert sim.object_vel()[0, :2] - v0 == pytest.approx([0.0, 0.5])
    assert ep.secured_at is None and not ep.secured and ep.tracker.failure_at[0] == 1.0
    assert ep.disturbances == 1 and ep.disturbed_at == 1.0
    # a palm-frame vector turns with the wrist's yaw
    sim.qpos[0, sim.wrist_qadr[3]] = np.pi / 2
    out = ep.disturb(services.DisturbRequest(kind="push", vector=[1.0, 0.0, 0.0], frame="palm"), 2)
    assert out["vector"] == pytest.approx([0.0, 1.0, 0.0])
    # armed: not within 1 mm of the object, so it waits; at its latest time it fires, once
    ep.armed = services.DisturbRequest(kind="push", vector=[0.1, 0, 0], within=0.001, latest=3)
    assert ep.refuse_arm() is not None
    assert ep.fire_if_due(2.5) is None and ep.armed is not None
    fired = ep.fire_if_due(3.0, stamp=12.0)
    assert fired["stamp"] == 12.0 and fired["distance"] > 0.001 and ep.armed is None
    assert ep.fire_if_due(3.04) is None and ep.disturbances == 3


def test_the_lift_test_finishes_the_episode_with_its_record(cube):
    sim = GraspSim([cube], n_envs=1)
    start = episode.draw_start(np.random.default_rng(0), cube, services.NORMAL, services.STATIC)
    episode.apply_start(sim, 0, 0, start)
    ep = episode.Episode(sim, 4, start, _info(cube))
    ep.armed = services.DisturbRequest(kind="push", vector=[0.1, 0, 0], within=0.01)
    rec = ep.lift_test("lift", 0, 0.5)
    assert ep.finished and ep.armed is None and ep.lift is rec
    assert rec["success"] is False and rec["episode"] == 4 and rec["object"] == "cube"
    assert rec["recovery_time"] is None and rec["failure_at"] is None
    assert ep.refuse_arm().startswith("episode 4 is finished")
    doc, log = ep.update(0.6)  # a finished episode tracks nothing more
    assert doc["finished"] and log == []
