"""Independent jobs as Ray tasks, one layer for every command that runs them (the ablation
study's training runs, the evaluation table's cells), so the same command runs on this machine
or on a cluster.

Without an address (and no RAY_ADDRESS) a local Ray instance starts with `num_cpus` CPUs and
stops when the jobs end; with one, the jobs go to that cluster (whose nodes hold this checkout
at the same path). Ctrl-C or SIGTERM in the driver shuts Ray down (a cluster's jobs still
queued or running are cancelled first, their processes killed), so nothing is left running;
what the jobs stored before stays, and the command resumes from it.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterable
from typing import Any


def init_ray(address: str | None, num_cpus: int):
    """Connect to the cluster at `address` / RAY_ADDRESS, else start a local instance with
    `num_cpus` CPUs (nothing leaves the machine: no usage stats, no dashboard)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    address = address or os.environ.get("RAY_ADDRESS")
    kw = dict(include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    # Ray's core worker replaces the driver's SIGTERM handler with one that dumps a stack
    # and exits 15: the command's own handling (a stop like Ctrl-C) is put back
    term = signal.getsignal(signal.SIGTERM)
    if address:
        ray.init(address=address, **kw)
    else:
        ray.init(address="local", num_cpus=num_cpus, object_store_memory=100 * 2**20, **kw)
    if term is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, term)
    return ray


WAIT_S = 0.2  # s between checks for a stop signal while the tasks run


class _StopSignals:
    """SIGINT and SIGTERM recorded (main thread only; elsewhere the process's own handlers
    stand), `check()` raising KeyboardInterrupt once one came; `restore()` puts the handlers
    back."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old: dict = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, lambda *_: self.event.set())

    def check(self) -> None:
        if self.event.is_set():
            raise KeyboardInterrupt

    def restore(self) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old = {}


def run_tasks(
    fn: Callable,
    payloads: Iterable[tuple[Any, tuple]],
    on_result: Callable[[Any, Any], None],
    *,
    address: str | None,
    num_cpus: int,
    cpus_per_task: int = 1,
    max_retries: int = 0,
    on_error: Callable[[Any, Exception], None] | None = None,
) -> None:
    """Run fn(*args) for each (key, args) of `payloads` as a Ray task of `cpus_per_task` CPUs;
    on_result(key, result) in this process as each ends (one writer for what they store).
    A task that raises goes to on_error(key, exc) (raised here without one). Ctrl-C or
    SIGTERM: the remaining tasks are cancelled, Ray stops, and KeyboardInterrupt propagates.

    The signals are only recorded while Ray waits, and acted on between its waits: a
    KeyboardInterrupt raised inside Ray's own code can be lost there (a Ctrl-C to the process
    group during `ray.wait`, in one test run on a loaded machine, let the table run to its end
    and exit 0)."""
    ray = init_ray(address, num_cpus)
    local = not (address or os.environ.get("RAY_ADDRESS"))
    refs: dict = {}
    stop = _StopSignals()
    try:
        task = ray.remote(num_cpus=cpus_per_task, max_retries=max_retries)(fn)
        refs = {task.remote(*args): key for key, args in payloads}
        while refs:
            stop.check()
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=WAIT_S)
            if not ready:
                continue
            key = refs.pop(ready[0])
            try:
                res = ray.get(ready[0])
            except Exception as e:  # noqa: BLE001 - the task's own error, reported per job
                if on_error is None:
                    raise
                on_error(key, e)
                continue
            on_result(key, res)
    except BaseException:
        # a local instance's shutdown ends its workers; cancelling them first raced their own
        # end on Ctrl-C (which reaches them too) and aborted the driver inside Ray
        if not local:
            for ref in refs:
                ray.cancel(ref, force=True)
        raise
    finally:
        stop.restore()
        ray.shutdown()
