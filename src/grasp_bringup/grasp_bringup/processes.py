"""The stack's node processes: where their executables and the parameter file are, starting one
in a namespace on a ROS domain (localhost only), stopping them in order. Shared by grasp_launch,
the node tests and the benchmarks."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path

from grasp_msgs_py import contract

NODES = (  # (label, package, executable = node name)
    ("sim", "grasp_sim_node", "sim_node"),
    ("perception", "grasp_perception_node", "perception_node"),
    ("policy", "grasp_policy_node", "policy_node"),
)


class StackError(RuntimeError):
    """The stack itself failed (exit code 2)."""


# --- files -----------------------------------------------------------------------------------
PARAMS_IN_TREE = Path("src/grasp_bringup/config/stack.yaml")  # the stack's parameter file


def repo_root() -> Path | None:
    """The source checkout this module lives in (src/grasp_bringup/grasp_bringup/processes.py),
    if it is one: the working directory of the nodes (relative model paths)."""
    root = Path(__file__).resolve().parents[3]
    return root if (root / PARAMS_IN_TREE).is_file() else None


def default_params_file() -> Path:
    """The stack's parameter file: the working directory's or the checkout's
    src/grasp_bringup/config/stack.yaml, else the installed grasp_bringup's."""
    for base in (Path.cwd(), repo_root()):
        if base is not None and (base / PARAMS_IN_TREE).is_file():
            return (base / PARAMS_IN_TREE).resolve()
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("grasp_bringup")) / "config" / "stack.yaml"
        if path.is_file():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    raise StackError(f"no parameter file: {PARAMS_IN_TREE} not found (pass --params-file)")


def find_executable(package: str, name: str) -> str:
    """A node's console script: next to this Python (the venv), on PATH, or lib/<package>/."""
    here = Path(sys.executable).parent / name
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    found = shutil.which(name)
    if found:
        return found
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        cand = Path(prefix) / "lib" / package / name
        if prefix and cand.is_file():
            return str(cand)
    raise StackError(f"executable {name} of {package} not found (run scripts/setup.sh)")


# --- child processes -------------------------------------------------------------------------
class Child:
    """One node process: its output is read by a thread and printed with a prefix."""

    def __init__(
        self,
        label: str,
        cmd: list[str],
        env: dict[str, str],
        cwd: Path,
        echo: Callable[[str], None],
        keep: int | None = 40,
    ) -> None:
        self.label = label
        self.cmd = cmd
        self.tail: deque[str] = deque(maxlen=keep)  # the last `keep` lines (None: all)
        # own process group: a terminal's Ctrl-C reaches the launcher only, which then stops
        # the nodes in order
        self.proc = subprocess.Popen(
            cmd,
            env=env,
            cwd=str(cwd),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._echo = echo
        self._reader = threading.Thread(target=self._read, name=f"log-{label}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            self._echo(line)

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def join_output(self, timeout: float = 2.0) -> None:
        self._reader.join(timeout=timeout)


def namespace_args(namespace: str | None) -> list[str]:
    """--ros-args remappings that start a node in `namespace` (e.g. "/robot1"): its relative
    topics and services move there, and so does /clock (rclpy's TimeSource subscribes to the
    absolute "/clock", so two simulators' clocks must be remapped apart)."""
    ns = normalize_namespace(namespace)
    if not ns:
        return []
    return ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]


def namespaced_params_file(params_file: Path, namespace: str | None) -> Path:
    """`params_file` with its node keys (`sim_node:`) made fully qualified for `namespace`
    (`/robot1/sim_node:`): a plain key matches the node in the root namespace only. The copy is
    written next to the system's temporary files; the root namespace gets the file itself."""
    import tempfile

    import yaml

    ns = normalize_namespace(namespace)
    if not ns:
        return params_file
    doc = yaml.safe_load(Path(params_file).read_text()) or {}
    out = {(k if str(k).startswith("/") else f"{ns}/{k}"): v for k, v in doc.items()}
    tag = ns.strip("/").replace("/", "_")
    fd, path = tempfile.mkstemp(prefix=f"grasp_params_{tag}_", suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(out, f)
    return Path(path)


def normalize_namespace(namespace: str | None) -> str:
    """ "" for the root namespace, else "/name" without a trailing slash."""
    ns = (namespace or "").strip().rstrip("/")
    if ns and not ns.startswith("/"):
        ns = "/" + ns
    return ns


def start_node(
    executable: str,
    domain_id: int,
    params_file: Path | None = None,
    overrides: Sequence[str] = (),
    echo: Callable[[str], None] | None = None,
    cwd: Path | None = None,
    keep: int | None = 40,
    namespace: str | None = None,
) -> Child:
    """One of NODES as a child process on `domain_id` (localhost only), with the parameter
    file and `NAME:=VALUE` overrides, in `namespace` (default: the root); its output goes to
    `echo` (default: dropped) and is kept in `Child.tail`."""
    package = {exe: pkg for _, pkg, exe in NODES}[executable]
    label = {exe: lab for lab, _, exe in NODES}[executable]
    cmd = [find_executable(package, executable), "--ros-args"]
    if params_file is not None:
        cmd += ["--params-file", str(namespaced_params_file(params_file, namespace))]
    for kv in overrides:
        cmd += ["-p", kv]
    cmd += namespace_args(namespace)
    env = contract.ros_env(domain_id)
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    return Child(label, cmd, env, cwd or repo_root() or Path.cwd(), echo or (lambda _: None), keep)


def stop_children(children: Sequence[Child], timeout: float, log: Callable[[str], None]) -> None:
    """SIGINT all, then SIGTERM the ones still running after `timeout`, then SIGKILL."""
    for sig, name in (
        (signal.SIGINT, "SIGINT"),
        (signal.SIGTERM, "SIGTERM"),
        (signal.SIGKILL, "SIGKILL"),
    ):
        alive = [c for c in children if c.returncode is None]
        if not alive:
            break
        if sig != signal.SIGINT:
            log(f"{', '.join(c.label for c in alive)} still running: sending {name}")
        for c in alive:
            c.signal(sig)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(c.returncode is None for c in alive):
            time.sleep(0.05)
    for c in children:
        c.join_output()
