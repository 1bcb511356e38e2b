"""Which machine a run or a measurement came from: recorded beside every figure."""

from __future__ import annotations

import os
import platform
from pathlib import Path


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
