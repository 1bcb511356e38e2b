"""`env_throughput.py` of two commits on this machine, alternating, with head / base ratios.

The machine's speed drifts by 25 % between runs and differs between machines, so a speed-up is
only measured against the old code in the same session: each commit is checked out into a
temporary git worktree and its own `benchmarks/env_throughput.py` runs with its own packages
first on PYTHONPATH (this venv's dependencies), base then head, `--repeats` times.

    python benchmarks/compare_commits.py BASE [--head HEAD] [--repeats 2] [-- ARGS...]

ARGS go to env_throughput.py (default: --n-envs 128 --steps 100). Printed per repeat and N: env
steps/s of one process, of two workers and of physics alone for base and head with head / base,
and the one-process stage costs of both, with the machine probe of each run that has one
(`machine_probe.py`: fixed work, so a slower reading is a slower machine).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(REPO), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def run(tree: Path, args: list[str], out: Path) -> dict:
    """One env_throughput.py run of the checkout `tree`; its JSON."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        str(p) for p in sorted((tree / "src").iterdir()) if p.is_dir()
    )
    cmd = [sys.executable, "benchmarks/env_throughput.py", *args, "--json", str(out)]
    res = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"compare_commits: {tree.name}: env_throughput failed:\n{res.stderr}")
    return json.loads(out.read_text())


def _pair(label: str, base: dict, head: dict, key: str) -> str:
    if key not in base or key not in head:
        return ""
    return f"; {label} {base[key]:6.0f} -> {head[key]:6.0f} ({head[key] / base[key]:.2f})"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index("--") if "--" in argv else len(argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", help="the commit to compare against (any git revision)")
    ap.add_argument("--head", default="HEAD", help="the commit measured (default HEAD)")
    ap.add_argument("--repeats", type=int, default=2, help="base/head alternations")
    args = ap.parse_args(argv[:split])
    bench = argv[split + 1 :] or ["--n-envs", "128", "--steps", "100"]
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    revs = {}
    for name in ("base", "head"):
        rev = getattr(args, name)
        try:
            revs[name] = git("rev-parse", "--verify", f"{rev}^{{commit}}")
        except subprocess.CalledProcessError:
            ap.error(f"{name} {rev!r}: not a commit of {REPO}")
    with tempfile.TemporaryDirectory(prefix="compare_commits_") as tmp:
        trees = {}
        for name, sha in revs.items():
            trees[name] = Path(tmp) / name
            git("worktree", "add", "--detach", str(trees[name]), sha)
        try:
            rows = []
            for rep in range(args.repeats):
                got = {
                    name: run(trees[name], bench, Path(tmp) / f"{name}_{rep}.json")
                    for name in ("base", "head")
                }
                rows.append(got)
                print(
                    f"repeat {rep + 1}: base {revs['base'][:9]}, head {revs['head'][:9]}, "
                    f"{got['head'].get('cpu_model', '?')}",
                    flush=True,
                )
                for name in ("base", "head"):  # runs of commits with benchmarks/machine_probe.py
                    if "probe_before" in got[name]:
                        probes = (got[name]["probe_before"], got[name]["probe_after"])
                        print(
                            f"  {name} run's machine probe, one core / both cores, fastest us: "
                            + ", then ".join(
                                f"{p['one_core_us'][0]:.1f} / {p['two_cores_us'][0]:.1f}"
                                for p in probes
                            )
                            + " (before, after)",
                            flush=True,
                        )
                for b, h in zip(got["base"]["runs"], got["head"]["runs"], strict=True):
                    print(
                        f"  N={b['n_envs']:4d}"
                        + _pair("one process", b, h, "env_steps_per_s")
                        + _pair("two workers", b, h, "workers_env_steps_per_s")
                        + _pair("physics alone", b, h, "physics_steps_per_s")
                        + f"; load {h['loadavg'][0]:.2f}",
                        flush=True,
                    )
                    sb, sh = b["stage_us_per_env_step"], h["stage_us_per_env_step"]
                    print(
                        "         us per env step (one process): "
                        + ", ".join(f"{k} {sb[k]:.0f} -> {sh[k]:.0f}" for k in sb if k in sh),
                        flush=True,
                    )
        finally:
            for tree in trees.values():
                git("worktree", "remove", "--force", str(tree))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
