"""`grasp_plot`: learning curves of training runs as PNGs (paper Fig. 8).

Reads `<run>/progress.csv` (one row per rollout: steps, wall_s, ep_return, r/<term>, ...) and,
if present, `<run>/eval.csv` (rows `steps,wall_s,lift_success,per_object_json`) and writes to
--out:
- `learning_curves.png`: the episode return and every reward term (unweighted, mean per step)
  against environment steps, one subplot each;
- `reward_<term>.png` / `ep_return.png` with --per-term: the same, one file each;
- `eval_success.png`: lift success of the periodic evaluation against steps and against wall
  minutes, with each training object's success as thin lines.
Several runs (--run A B) are overlaid, labelled by their folder names.

    grasp_plot --run runs/ppo_full --out runs/ppo_full/plots --smooth 5
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


class LogError(ValueError):
    """A missing or unreadable log; names the file."""


def read_progress(path: Path) -> dict[str, np.ndarray]:
    """Columns of progress.csv as float arrays (non-numbers read as NaN)."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except FileNotFoundError as e:
        raise LogError(f"{path}: not found (is this a run folder of grasp_train?)") from e
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise LogError(f"{path}: cannot read ({e})") from e
    if not rows:
        raise LogError(f"{path}: no rows yet")
    if "steps" not in rows[0]:
        raise LogError(f"{path}: no 'steps' column (columns: {', '.join(rows[0])})")

    def num(s: str | None) -> float:
        try:
            return float(s)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return float("nan")

    return {k: np.array([num(r.get(k)) for r in rows]) for k in rows[0]}


def read_eval(path: Path) -> dict | None:
    """eval.csv as arrays steps, wall_s, lift and per-object success (None if absent/empty).

    The last field is JSON and holds commas, so each line is split at its first three."""
    if not path.exists():
        return None
    steps, wall, lift, per = [], [], [], []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.startswith("steps"):
            continue
        parts = line.split(",", 3)
        try:
            steps.append(float(parts[0]))
            wall.append(float(parts[1]))
            lift.append(float(parts[2]))
            per.append(json.loads(parts[3]) if len(parts) > 3 and parts[3].strip() else {})
        except (ValueError, IndexError) as e:
            raise LogError(f"{path}:{i}: bad row {line!r} ({e})") from e
    if not steps:
        return None
    objs = list(dict.fromkeys(k for p in per for k in p))
    return {
        "steps": np.array(steps),
        "wall_s": np.array(wall),
        "lift": np.array(lift),
        "per_object": {o: np.array([p.get(o, np.nan) for p in per]) for o in objs},
    }


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over `window` points, NaN-aware (window 1: unchanged)."""
    if window <= 1 or len(y) == 0:
        return y
    ok = np.isfinite(y)
    c = np.cumsum(np.where(ok, y, 0.0))
    n = np.cumsum(ok)
    lo = np.arange(len(y)) - window
    c_lo = np.where(lo >= 0, c[np.maximum(lo, 0)], 0.0)
    n_lo = np.where(lo >= 0, n[np.maximum(lo, 0)], 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (c - c_lo) / (n - n_lo)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _curve(ax, x, y, label, window, colour) -> None:
    if window > 1:
        ax.plot(x, y, color=colour, alpha=0.25, linewidth=0.8)
    ax.plot(x, smooth(y, window), color=colour, linewidth=1.5, label=label)


def _panels(runs: dict[str, dict]) -> list[str]:
    """ep_return, then every r/<term> column of any run, in log order."""
    cols = ["ep_return"]
    for prog in runs.values():
        cols += [c for c in prog if c.startswith("r/") and c not in cols]
    return cols


def read_weights(run: Path) -> dict[str, float]:
    """The run's reward scales by term (from <run>/config.json; empty if unreadable)."""
    try:
        cfg = json.loads((run / "config.json").read_text())
        return {k: float(v) for k, v in cfg["env"]["reward_scales"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _title(col: str, weights: dict[str, float] | None = None) -> str:
    if col == "ep_return":
        return "episode return"
    term = col[2:]
    w = (weights or {}).get(term)
    # the run directory's config: a resumed lineage may have used other weights before
    return f"r: {term.replace('_', ' ')}" + ("" if w is None else f" (final weight {w:g})")


def plot_runs(
    runs: dict[str, dict],
    evals: dict[str, dict | None],
    out: Path,
    window: int = 1,
    per_term: bool = False,
    dpi: int = 120,
    weights: dict[str, float] | None = None,
) -> list[Path]:
    """Write the figures; returns their paths. weights: reward scales shown in the titles."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colour = {name: colours[i % len(colours)] for i, name in enumerate(runs)}
    cols = _panels(runs)
    written = []

    ncols = min(4, len(cols))
    nrows = -(-len(cols) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 3 * nrows), squeeze=False)
    for ax, col in zip(axes.flat, cols, strict=False):
        for name, prog in runs.items():
            if col in prog:
                _curve(ax, prog["steps"], prog[col], name, window, colour[name])
        ax.set_title(_title(col, weights), fontsize=10)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(cols) :]:
        ax.axis("off")
    if len(runs) > 1:
        axes.flat[0].legend(fontsize=8)
    fig.suptitle("training curves" + (f" (moving average of {window})" if window > 1 else ""))
    fig.tight_layout()
    written.append(out / "learning_curves.png")
    fig.savefig(written[-1], dpi=dpi)
    plt.close(fig)

    if per_term:
        for col in cols:
            fig, ax = plt.subplots(figsize=(5, 3.5))
            for name, prog in runs.items():
                if col in prog:
                    _curve(ax, prog["steps"], prog[col], name, window, colour[name])
            ax.set_title(_title(col, weights))
            ax.set_xlabel("environment steps")
            ax.grid(alpha=0.3)
            if len(runs) > 1:
                ax.legend(fontsize=8)
            fig.tight_layout()
            fname = "ep_return.png" if col == "ep_return" else f"reward_{col[2:]}.png"
            written.append(out / fname)
            fig.savefig(written[-1], dpi=dpi)
            plt.close(fig)

    have = {k: v for k, v in evals.items() if v is not None}
    if have:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
        for name, ev in have.items():
            for ax, x in ((a1, ev["steps"]), (a2, ev["wall_s"] / 60.0)):
                ax.plot(
                    x,
                    ev["lift"],
                    "o-",
                    color=colour[name],
                    linewidth=1.8,
                    markersize=3,
                    label=f"{name}: mean" if len(have) > 1 else "mean",
                )
                for obj, y in ev["per_object"].items():
                    ax.plot(x, y, color=colour[name], alpha=0.35, linewidth=0.8)
                    if len(have) == 1 and len(x):
                        ax.annotate(obj, (x[-1], y[-1]), fontsize=6, alpha=0.7)
        a1.set_xlabel("environment steps")
        a2.set_xlabel("wall minutes")
        a1.set_ylabel("lift success (training objects)")
        for ax in (a1, a2):
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        a1.legend(fontsize=8)
        fig.suptitle("periodic evaluation: lift success (thin: each object)")
        fig.tight_layout()
        written.append(out / "eval_success.png")
        fig.savefig(written[-1], dpi=dpi)
        plt.close(fig)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp_plot", description=__doc__.split("\n")[0])
    ap.add_argument(
        "--run",
        nargs="+",
        required=True,
        metavar="DIR",
        help="run folder(s) of grasp_train (overlaid)",
    )
    ap.add_argument("--out", help="output folder (default: <first run>/plots)")
    ap.add_argument("--smooth", type=int, default=1, help="moving-average window (rollouts)")
    ap.add_argument("--per-term", action="store_true", help="also one PNG per curve")
    ap.add_argument("--dpi", type=int, default=120)
    args = ap.parse_args(argv)
    if args.smooth < 1:
        ap.error(f"--smooth must be >= 1, got {args.smooth}")
    if not 20 <= args.dpi <= 600:
        ap.error(f"--dpi must be in 20..600, got {args.dpi}")
    runs, evals = {}, {}
    for r in args.run:
        d = Path(r)
        if not d.is_dir():
            ap.error(f"--run: {d} is not a folder")
        name = d.resolve().name
        if name in runs:
            name = str(d)
        try:
            runs[name] = read_progress(d / "progress.csv")
            evals[name] = read_eval(d / "eval.csv")
        except LogError as e:
            ap.error(f"--run: {e}")
    out = Path(args.out) if args.out else Path(args.run[0]) / "plots"
    try:
        # the first run's weights (overlaid runs may differ: then the titles describe the first)
        weights = read_weights(Path(args.run[0]))
        paths = plot_runs(runs, evals, out, args.smooth, args.per_term, args.dpi, weights)
    except OSError as e:
        ap.error(f"--out: cannot write to {out} ({e})")
    for p in paths:
        print(p)
    if all(v is None for v in evals.values()):
        print("no eval.csv rows yet: eval_success.png not written", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
