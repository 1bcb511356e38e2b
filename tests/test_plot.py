"""grasp_plot: PNGs from a tiny synthetic run folder; missing logs name the file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from grasp_learning import plot
from grasp_learning.reward import TERMS

COLUMNS = (
    ["steps", "wall_s", "fps", "ep_return", "ep_length", "ep_self_collision"]
    + [f"r/{t}" for t in TERMS]
    + ["policy_loss", "value_loss", "approx_kl", "std"]
)


def _fake_run(run, n=12, evals=3):
    run.mkdir()
    rng = np.random.default_rng(0)
    lines = [",".join(COLUMNS)]
    for i in range(n):
        row = [2048 * (i + 1), 8.0 * (i + 1), 256.0, 10.0 + i, 50.0, 0.0]
        row += list(rng.uniform(0, 1, len(TERMS))) + ["nan", 1.0, 0.01, 0.6]
        lines.append(",".join(str(v) for v in row))
    (run / "progress.csv").write_text("\n".join(lines) + "\n")
    rows = []
    for k in range(evals):  # the per-object JSON holds commas, as train.py writes it
        per = {"cube": 0.2 * k, "013_apple": 0.1 * k}
        rows.append(f"{8192 * (k + 1)},{30.0 * (k + 1):.1f},{0.15 * k:.3f},{json.dumps(per)}")
    (run / "eval.csv").write_text("\n".join(rows) + "\n")
    (run / "config.json").write_text(json.dumps({"env": {"reward_scales": {"reach": 2.0}}}))


def test_pngs_from_synthetic_logs(tmp_path, capsys):
    run, out = tmp_path / "run_a", tmp_path / "plots"
    _fake_run(run)
    assert plot.main(["--run", str(run), "--out", str(out), "--smooth", "3", "--per-term"]) == 0
    names = {"learning_curves.png", "eval_success.png", "ep_return.png"}
    names |= {f"reward_{t}.png" for t in TERMS}
    assert names <= {p.name for p in out.iterdir()}
    for name in ("learning_curves.png", "eval_success.png"):
        img = np.asarray(Image.open(out / name).convert("RGB"))
        assert img.shape[0] > 100 and img.std() > 5.0
    ev = plot.read_eval(run / "eval.csv")
    assert ev["lift"].tolist() == [0.0, 0.15, 0.3]
    assert ev["per_object"]["cube"].tolist() == pytest.approx([0.0, 0.2, 0.4])


def test_overlay_and_no_eval(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    _fake_run(a)
    _fake_run(b, n=5)
    (b / "eval.csv").unlink()
    assert plot.main(["--run", str(a), str(b)]) == 0
    assert (a / "plots" / "learning_curves.png").exists()


def test_missing_progress_names_file(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as e:
        plot.main(["--run", str(tmp_path / "empty")])
    assert e.value.code == 2
    assert "progress.csv" in capsys.readouterr().err


def test_smooth_is_nan_aware():
    y = np.array([1.0, np.nan, 3.0, 5.0])
    assert plot.smooth(y, 2).tolist() == [1.0, 1.0, 3.0, 4.0]
