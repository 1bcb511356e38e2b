"""Which machine a run or a measurement came from: recorded beside every figure."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def cpu_model() -> str:
    """The CPU's model name: runs on different machines of one kind differ by more than an hour's
    drift (floating-point results too), so every run says which it was."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def describe() -> dict:
    """CPU model, CPU count and the load average now."""
    return {"cpu": cpu_model(), "cpus": os.cpu_count(), "load": round(os.getloadavg()[0], 2)}


def probe(repeats: int = 3) -> dict:
    """`benchmarks/machine_probe.probe` of the repository (fixed MuJoCo work timed on one core
    and on both: how fast this machine is now), with its one-line text; {"error": ...} where
    the benchmark is not there (an installed package without the repository)."""
    path = REPO / "benchmarks" / "machine_probe.py"
    try:
        # importable by name: the probe's worker processes (spawned) import it again
        if str(path.parent) not in sys.path:
            sys.path.insert(0, str(path.parent))
        import machine_probe as mod

        reading = mod.probe(repeats)
        reading["text"] = mod.describe(reading)
        return reading
    except Exception as e:  # a figure does not depend on it: record why it is missing
        return {"error": f"{path}: {type(e).__name__}: {e}"}
