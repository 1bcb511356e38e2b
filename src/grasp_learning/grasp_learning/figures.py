"""The evaluation report's figures, rendered offscreen from replays of stored table trials.

A replay reruns a stored trial's whole job (its object, row, noise, test and every trial index
of the job, batched as stored), so the trial is the one in the table, and renders or records
its simulation on the way (`trial.run_trials` hooks). Each figure's provenance (which trial,
which run) goes into <figure folder>/figures.json, which the report quotes.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from grasp_learning import table, trial
from grasp_msgs_py import contract

W, H = 640, 480


def _spec(meta: dict, name: str):
    """The ObjectSpec of a stored table's object (by name, else by its recorded source)."""
    from grasp_sim_node import objects as objmod

    for o in meta["identity"]["objects"]:
        if o["name"] == name:
            try:
                return objmod.load_object(name)
            except Exception:
                return objmod.load_object(o["source"])
    raise KeyError(name)


def _context(meta: dict, obj: str) -> table.Context:
    ident = meta["identity"]
    return table.Context(
        ident["model"],
        meta["env_config"],
        meta["baseline_params"],
        {obj: _spec(meta, obj)},
        ident["indices"],
    )


def replay(meta: dict, rec: dict, on_step=None, on_end=None) -> tuple[trial.TrialResult, int]:
    """Rerun the job of stored trial `rec` with hooks; returns its result and env row."""
    from grasp_learning.config import EnvConfig

    ctx = _context(meta, rec["obj"])
    row = table.ROW_BY_NAME[rec["row"]]
    res = trial.run_trials(
        table.make_policy(row, ctx, len(ctx.indices)),
        ctx.objects[rec["obj"]],
        row.task,
        ctx.indices,
        noise=rec["noise"],
        test=rec["test"],
        config=EnvConfig.from_dict(meta["env_config"]),
        on_step=on_step,
        on_end=on_end,
    )
    e = ctx.indices.index(rec["index"])
    return res[e], e


def _pick(records: list[dict], **want) -> list[dict]:
    return [r for r in records if all(r.get(k) == v for k, v in want.items())]


def _label(rec: dict) -> str:
    return (
        f"{rec['row']} {'noisy' if rec['noise'] else 'noise-free'} {rec['test']}, "
        f"{rec['obj']}, trial {rec['index']} (seed {rec['seed']})"
    )


class Shooter:
    """Renders env `e` of a simulation through its visual twin, from a camera that looks at
    the palm and the object from the hand's side."""

    def __init__(self, sim, e: int, width: int = W, height: int = H):
        from grasp_sim_node import render

        self.render = render
        self.fig = render.FigureScene(sim, e)
        self.r = render.make_renderer(self.fig.model, width, height)
        self.sim, self.e = sim, e

    def shot(self, distance: float = 0.5, elevation: float = -28.0, side: float = 120.0):
        d = self.fig.sync()
        rot, palm = self.sim.palm_pose()
        yaw = float(np.degrees(np.arctan2(rot[self.e][1, 0], rot[self.e][0, 0])))
        lookat = (palm[self.e] + self.sim.object_com()[self.e]) / 2.0
        cam = self.render.free_camera(yaw + side, elevation, distance, lookat)
        return self.render.render_rgb(self.r, d, cam, 45.0)

    def close(self) -> None:
        self.r.close()


def _grid(images: list[np.ndarray], titles: list[str], cols: int, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = -(-len(images) // cols)
    width = max(3.2 * cols, 6.0)  # room for the title
    fig, axes = plt.subplots(rows, cols, figsize=(width, 2.6 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, img, t in zip(axes.flat, images, titles, strict=False):
        ax.imshow(img)
        ax.set_title(t, fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- the figures
def fig5(meta, records, out: Path) -> dict:
    """A successful static noise-free grasp of every object, at the end of its lift test."""
    images, titles, used = [], [], []
    for o in meta["identity"]["objects"]:
        ok = _pick(records, row="static", noise=False, test="lift", obj=o["name"], success=True)
        if not ok:
            continue
        rec = ok[0]
        shots: list = []

        def end(env, rec=rec, shots=shots):
            e = meta["identity"]["indices"].index(rec["index"])
            s = Shooter(env.sim, e)
            shots.append(s.shot(distance=0.45, elevation=-20.0, side=125.0))
            s.close()

        res, _ = replay(meta, rec, on_end=end)
        images.append(shots[0])
        titles.append(o["name"] + ("" if res.success else " (replay failed)"))
        used.append(_label(rec))
    if not images:
        return {"note": "no successful static noise-free lift trial stored"}
    cols = min(4, len(images))
    _grid(images, titles, cols, out, "successful grasps (static, noise-free), after the lift")
    return {"source": "; ".join(used)}


def fig6(meta, records, out: Path) -> dict:
    """Finger positions and torques and hand velocities over one static grasp."""
    # a successful one if stored, else any (its label says so)
    ok = _pick(records, row="static", noise=False, test="lift", success=True)
    ok = ok or _pick(records, row="static", noise=False, test="lift")
    if not ok:
        return {"note": "no static noise-free lift trial stored"}
    rec = ok[0]
    e = meta["identity"]["indices"].index(rec["index"])
    log: dict[str, list] = {"t": [], "q": [], "tau": [], "v": [], "target": []}

    def step(k, env, act):
        from grasp_msgs_py import actions, hand

        sim = env.sim
        log["t"].append((k + 1) * sim.control_dt)
        q = sim.finger_q()[e]
        log["q"].append([q[hand.FINGER_JOINTS.index(f"{f}_prox")] for f in hand.FINGERS])
        log["tau"].append(sim.finger_tau()[e][1:])
        log["v"].append(sim.qvel[e, sim.wrist_dadr][[0, 1, 3]])
        _, f = actions.to_physical(np.asarray(act[e : e + 1], float), env.cfg.action)
        log["target"].append(f[0][1:])

    res, _ = replay(meta, rec, on_step=step)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(log["t"])
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    q, tg = np.degrees(np.array(log["q"])), np.degrees(np.array(log["target"]))
    for i, f in enumerate(("f1", "f2", "f3")):
        (line,) = ax[0].plot(t, q[:, i], label=f"{f} proximal")
        ax[0].plot(t, tg[:, i], "--", color=line.get_color(), linewidth=0.8)
    ax[0].set_ylabel("finger angle (deg)\n(dashed: target)")
    tau = np.array(log["tau"])
    for i, f in enumerate(("f1", "f2", "f3")):
        ax[1].plot(t, tau[:, i], label=f)
    ax[1].set_ylabel("finger torque (N m)")
    v = np.array(log["v"])
    ax[2].plot(t, v[:, 0], label="vx (m/s)")
    ax[2].plot(t, v[:, 1], label="vy (m/s)")
    ax[2].plot(t, v[:, 2], label="yaw rate (rad/s)")
    ax[2].set_ylabel("hand velocity")
    ax[2].set_xlabel("time (s)")
    if rec.get("secured_at") is not None:
        for a in ax:
            a.axvline(rec["secured_at"], color="k", alpha=0.3, linewidth=0.8)
    for a in ax:
        a.legend(fontsize=7, loc="upper right")
        a.grid(alpha=0.3)
    fig.suptitle(f"one static grasp: {rec['obj']} (vertical line: secured)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"source": _label(rec) + ("" if res.success else " (a failed trial)")}


def _strip(meta, records, out: Path, row: str, title: str, n: int = 6) -> dict:
    cands = _pick(records, row=row, noise=False, test="lift", success=True)
    rec_ok = [r for r in cands if r.get("recovery_time") is not None]
    clean = [r for r in rec_ok if not r.get("reopen_outer_contact")]
    pool = clean or rec_ok or cands or _pick(records, row=row, noise=False, test="lift")
    if not pool:
        return {"note": f"no {row} noise-free lift trial stored"}
    rec = pool[0]
    e = meta["identity"]["indices"].index(rec["index"])
    dt = meta["env_config"]["n_substeps"] * contract.PHYSICS_DT
    end = (rec.get("secured_at") or rec.get("interaction_s") or 4.0) + 0.4
    end = min(end, rec.get("interaction_s") or end)
    steps = sorted({max(0, int(round(t / dt)) - 1) for t in np.linspace(dt, end, n)})
    frames, times = [], []
    shooter: list = []

    def step(k, env, act):
        if k in steps:
            if not shooter:
                shooter.append(Shooter(env.sim, e))
            frames.append(shooter[0].shot(distance=0.6, elevation=-45.0, side=95.0))
            times.append((k + 1) * dt)

    res, _ = replay(meta, rec, on_step=step)
    if shooter:
        shooter[0].close()
    _grid(frames, [f"t = {t:.2f} s" for t in times], len(frames), out, title + f": {rec['obj']}")
    return {"source": _label(rec) + ("" if res.success else " (replay failed)")}


def fig9(meta, records, out: Path) -> dict:
    """Noise-free and Eq. 7 noisy downsampled clouds (P, 32 points) of three objects."""
    from grasp_learning.config import EnvConfig
    from grasp_learning.env import GraspVecEnv

    objs = [o["name"] for o in meta["identity"]["objects"]][:3]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(4 * len(objs), 4))
    idx = meta["identity"]["indices"][0]
    for i, name in enumerate(objs):
        spec = _spec(meta, name)
        clouds = {}
        for noisy in (False, True):
            cfg = EnvConfig.from_dict(
                {**meta["env_config"], "noise_sigma": trial.NOISE_SIGMA if noisy else 0.0}
            )
            env = GraspVecEnv(1, cfg, objects=[spec])
            trial.prepare_trials(env, name, "static", [idx])
            env.reset()
            res = env._perceive(np.arange(1))
            k = int(res.n_valid[0])
            clouds[noisy] = (res.points[0][:k], res.dense[0][res.dense_mask[0]])
        ax = fig.add_subplot(1, len(objs), i + 1, projection="3d")
        d = clouds[False][1]
        ax.scatter(*d.T, s=1, c="0.75", label="dense, noise-free")
        ax.scatter(*clouds[False][0].T, s=14, c="tab:blue", label="P, noise-free")
        ax.scatter(*clouds[True][0].T, s=14, c="tab:red", label="P, sigma = 1 cm")
        ax.set_title(name, fontsize=9)
        ax.set_box_aspect(np.ptp(np.vstack([d, clouds[True][0]]), axis=0) + 1e-3)
        ax.tick_params(labelsize=6)
        if i == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("down-sampled object clouds (32 points) with the Eq. 7 noise", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"source": f"static starts of trial {idx} ({', '.join(objs)}), world frame, metres"}


def default_curves(meta: dict) -> Path | None:
    """The shipped policy's run logs, committed under results/<run>/ (its card's last stage)."""
    try:
        from grasp_policy_node.policy import read_card

        lineage = read_card(meta["identity"]["model"]).get("lineage") or []
        run = Path(lineage[-1]["run"]).name
    except Exception:
        return None
    path = table.REPO / "results" / run
    return path if (path / "progress.csv").exists() else None


def fig8(meta, out_dir: Path, curves: str | None) -> dict:
    from grasp_learning import plot

    run = Path(curves) if curves else default_curves(meta)
    if run is None or not (run / "progress.csv").exists():
        return {
            "note": "the shipped policy's training logs are not committed (results/<run>/"
            "progress.csv of its card's last lineage stage); pass --curves RUN"
        }
    with tempfile.TemporaryDirectory() as tmp:
        paths = plot.plot_runs(
            {run.name: plot.read_progress(run / "progress.csv")},
            {run.name: plot.read_eval(run / "eval.csv")},
            Path(tmp),
            window=5,
            weights=plot.read_weights(run),
        )
        for p in paths:
            if p.name in ("learning_curves.png", "eval_success.png"):
                dest = "fig8_" + p.name.replace("eval_success", "eval_success")
                shutil.copy(p, out_dir / dest)
    try:
        rel = run.resolve().relative_to(table.REPO)
    except ValueError:
        rel = run
    return {"source": f"{rel}/progress.csv and eval.csv"}


def render_all(meta, records, out_dir: Path, only: set | None = None, curves=None) -> dict:
    """Render the figures (all, or `only` their keys) into out_dir; returns the provenance."""
    from grasp_learning import report

    out_dir.mkdir(parents=True, exist_ok=True)
    info_path = out_dir / "figures.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    jobs = {
        "fig5": lambda p: fig5(meta, records, p),
        "fig6": lambda p: fig6(meta, records, p),
        "fig7a": lambda p: _strip(meta, records, p, "close_fingers", "close-fingers recovery"),
        "fig7b": lambda p: _strip(meta, records, p, "shallow_grasp", "shallow-grasp recovery"),
        "fig7c": lambda p: _strip(meta, records, p, "carried", "chase of a carried object"),
        "fig9": lambda p: fig9(meta, records, p),
    }
    for key, fn in jobs.items():
        if only is not None and key not in only:
            continue
        fname = report.FIGURES[key][0]
        print(f"grasp_report: rendering {fname}", file=sys.stderr, flush=True)
        (out_dir / fname).unlink(missing_ok=True)
        info[fname] = fn(out_dir / fname)
    if only is None or "fig8" in only:
        r = fig8(meta, out_dir, curves)
        info[report.FIGURES["fig8"][0]] = r
        info[report.FIGURES["fig8_eval"][0]] = r
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    return info
