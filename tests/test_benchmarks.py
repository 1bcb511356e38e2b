"""The benchmark helpers other figures rest on: the machine probe, the physics variants and the
throughput benchmark's policy-rate what-if."""

from __future__ import annotations

import importlib
from pathlib import Path

import mujoco
import pytest

from grasp_sim_node import objects, scene
from grasp_sim_node.sim import GraspSim

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
MULTICCD = int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)


@pytest.fixture
def bench(monkeypatch):
    """Import a benchmark module by name (the probe's spawned processes import it too)."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module


def test_machine_probe_times_one_core_and_both(bench, capsys):
    probe = bench("machine_probe")
    p = probe.probe(repeats=2)
    for key in ("one_core_us", "two_cores_us"):
        fastest, median = p[key]
        assert 0.0 < fastest <= median < 1e4
    assert p["repeats"] == 2
    assert probe.describe(p).startswith("machine probe (mj_step of one fixed state")
    with pytest.raises(SystemExit):
        probe.main(["--repeats", "0"])
    assert "--repeats must be >= 1" in capsys.readouterr().err


def test_physics_variant_patches_every_model_only_inside_the_block(bench):
    options = bench("physics_options")
    build = scene.build_models
    cube = objects.make_cube()
    with options.patched_models(options.VARIANTS["multi-contact off"]):
        sim = GraspSim([cube, objects.load_object("013_apple")], n_envs=2)
        assert all(m.opt.disableflags & MULTICCD for m in sim.models)
        sim.active[:] = 1
        sim.use_models()
        assert sim.batch.get_model(1).opt.disableflags & MULTICCD
    assert scene.build_models is build
    assert not GraspSim([cube], n_envs=1).model.opt.disableflags & MULTICCD


def test_physics_options_refuses_grasp_eval_arguments_without_a_variant(bench, capsys):
    options = bench("physics_options")
    with pytest.raises(SystemExit):
        options.main(["--", "--objects", "test"])
    assert "with --eval VARIANT" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        options.main(["--eval", "no such variant"])
    assert "invalid choice" in capsys.readouterr().err


def test_env_throughput_what_if_runs_the_env_and_its_physics_at_that_rate(bench, capsys):
    throughput = bench("env_throughput")
    r = throughput.run(n_envs=2, steps=2, warmup=0, seed=0, nthread=1, substeps=10)
    assert r["steps"] == 2 and r["physics_steps_per_s"] > 0
    assert r["env_sim_s_per_s"] == pytest.approx(r["env_steps_per_s"] * 0.02)
    assert r["physics_sim_s_per_s"] == pytest.approx(r["physics_steps_per_s"] * 0.02)
    with pytest.raises(SystemExit):
        throughput.main(["--substeps", "0"])
    assert "--substeps must be >= 1, got 0" in capsys.readouterr().err


def test_train_throughput_times_each_update_stage_of_the_schedule(bench, tmp_path):
    """The recipe's rate is its whole budget's: a schedule that changes the minibatch size
    splits the budget into stages of one update cost, each weighted by its steps."""
    tt = bench("train_throughput")
    total = 4_500_000
    stages = tt.update_stages(tt.RECIPE)
    assert sum(share for share, _ in stages) == pytest.approx(1.0)
    assert [v["batch_size"] for _, v in stages] == [256, 512]
    assert stages[0][0] == pytest.approx(1_500_000 / total)
    config = tmp_path / "config.json"
    config.write_text(
        '{"total_timesteps": 1000, "n_envs": 4, "n_workers": 1, "n_steps": 8, "batch_size": 8,'
        ' "schedule": {"batch_size": {"points": [[0, 8], [250, 16], [500, 16], [750, 32]],'
        ' "interp": "step"}}}'
    )
    assert tt.update_stages(config) == [
        (0.25, {"batch_size": 8, "n_epochs": 5}),
        (0.5, {"batch_size": 16, "n_epochs": 5}),
        (0.25, {"batch_size": 32, "n_epochs": 5}),
    ]
    # a stage twice as slow over half the steps: 2/3 of the fast stage's rate in all
    assert tt.recipe_rate([100.0, 50.0], [(0.5, {}), (0.5, {})]) == pytest.approx(200 / 3)


def test_train_throughput_times_the_loop_with_a_stage_fixed(bench):
    """One stage's rate: the scheduled value fixed, the update's share of the time measured."""
    tt = bench("train_throughput")
    smoke = Path(tt.ROOT) / "configs" / "smoke.json"
    rate, update_share = tt.train_rate(smoke, rollouts=2, fixed={"batch_size": 16})
    assert rate > 0 and 0.0 < update_share < 1.0
