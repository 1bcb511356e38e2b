"""What the ablation study's Ray layer costs: the same study jobs plainly and through Ray.

The study (`grasp_study`) runs each configuration as a Ray task; the issue allows the Ray layer
at most 5 % over a plain run. Both sides run the same `--jobs` jobs (`study.run_job`: train the
smoke config to `--steps` env steps, export, evaluate one trial per start kind; seeds 1..N) in
a fresh interpreter each, so both pay Python's start and the imports: plainly (`run_job` called
for each job in turn, in the process) and through the layer the study uses (`study.run_jobs`:
a local Ray instance with two CPUs, one task per job, one after another, shutdown). Sides
alternate for `--repeats` rounds; the print gives each side's wall seconds (median), their
ratio, Ray's cost in seconds (its start and shutdown, once per study, and the task workers'
imports: what a longer run dilutes), the load average before and after and the machine probe.
At the default size Ray's start dominates: the ratio says what it costs on tiny jobs, the
projection what it costs on a study run of an hour.

    python benchmarks/ray_overhead.py [--steps 1024] [--jobs 2] [--repeats 1] [--json OUT]

`--json results/ablation/ray_overhead.json` stores the figures `grasp_study --report` quotes.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke.json"
STUDY_RUN_S = 3600.0  # a study run is an hour or more of training on this machine


def child(side: str, root: Path, steps: int, jobs: int) -> None:
    """One side, in this process: the jobs plainly or through the Ray layer."""
    import dataclasses

    from grasp_learning import study

    recipe = study.load_recipe(SMOKE)
    recipe["eval_every"] = 10 * steps  # the periodic evaluation is the trainer's, not Ray's
    todo = [
        study.make_job(recipe, root, "complete", s, steps, 1, "best", False)
        for s in range(1, jobs + 1)
    ]
    if side == "plain":
        res = [study.run_job(dataclasses.asdict(j)) for j in todo]
    else:
        rec = {"id": "bench", "start": time.time(), "launched": [], "finished": []}
        res = study.run_jobs(todo, None, study.CPUS_PER_JOB, rec)
    bad = [r for r in res if r.get("status") != "finished"]
    if bad:
        raise SystemExit(f"{side}: jobs did not finish: {bad}")


def timed(side: str, steps: int, jobs: int) -> float:
    root = Path(tempfile.mkdtemp(prefix=f"ray_overhead_{side}_"))
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.setdefault("MUJOCO_GL", "egl")
    cmd = [sys.executable, __file__, "--child", side, "--root", str(root)]
    cmd += ["--steps", str(steps), "--jobs", str(jobs)]
    t = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if out.returncode:
        raise SystemExit(f"{side} failed:\n{out.stdout}\n{out.stderr}")
    done = [json.loads(p.read_text()) for p in sorted(root.glob("*/done.json"))]
    train = sum(d["train_wall_s"] for d in done)
    ev = sum(d["eval_wall_s"] for d in done)
    print(
        f"  {side:5s}: {wall:6.1f} s ({len(done)} jobs: training {train:.1f} s, "
        f"evaluation {ev:.1f} s)",
        flush=True,
    )
    shutil.rmtree(root, ignore_errors=True)
    return wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1024, help="env steps of the job's training")
    ap.add_argument("--jobs", type=int, default=2, help="study jobs per side")
    ap.add_argument("--repeats", type=int, default=1, help="rounds of plain, then Ray")
    ap.add_argument("--json", type=Path, metavar="OUT", help="write the figures here")
    ap.add_argument("--child", choices=("plain", "ray"), help=argparse.SUPPRESS)
    ap.add_argument("--root", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or args.jobs < 1:
        ap.error("--steps, --jobs and --repeats must be >= 1")
    if args.child:
        child(args.child, args.root, args.steps, args.jobs)
        return 0
    from machine_probe import describe, probe

    load_before = os.getloadavg()[0]
    print(f"load average {load_before:.2f} ({os.cpu_count()} CPUs) before")
    before = probe()
    print(describe(before), flush=True)
    plain, ray = [], []
    for r in range(args.repeats):
        print(f"round {r + 1}/{args.repeats}: {args.jobs} jobs of {args.steps} env steps (smoke)")
        plain.append(timed("plain", args.steps, args.jobs))
        ray.append(timed("ray", args.steps, args.jobs))
    p, q = statistics.median(plain), statistics.median(ray)
    cost = q - p
    load_after = os.getloadavg()[0]
    print(f"load average {load_after:.2f} after")
    projected = 1 + max(cost, 0.0) / (args.jobs * STUDY_RUN_S)
    print(
        f"plain {p:.1f} s, through Ray {q:.1f} s: ratio {q / p:.3f} (limit 1.05); Ray's cost "
        f"{cost:+.1f} s for {args.jobs} jobs: on study runs of {STUDY_RUN_S / 3600:.0f} h a "
        f"ratio of at most {projected:.4f} per study "
        f"of {args.jobs} jobs, {1 + max(cost, 0.0) / STUDY_RUN_S:.4f} were it all one job's"
    )
    if args.json:
        from grasp_learning.machine import describe as machine

        record = {
            "command": "python benchmarks/ray_overhead.py " + " ".join(argv or sys.argv[1:]),
            "steps": args.steps,
            "jobs": args.jobs,
            "plain_s": plain,
            "ray_s": ray,
            "ratio": q / p,
            "ray_cost_s": cost,
            "study_run_s": STUDY_RUN_S,
            "projected_ratio": projected,
            "load_before": load_before,
            "load_after": load_after,
            "probe_before_text": describe(before),
            "machine": machine(),
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
