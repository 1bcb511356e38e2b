"""The workspace is five real ament_python packages that colcon builds and .venv has installed."""

from __future__ import annotations

import configparser
import json
import os
import stat
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
VENV_BIN = REPO / ".venv" / "bin"

# package -> sibling packages it depends on
SIBLINGS = {
    "grasp_msgs_py": [],
    "grasp_sim_node": ["grasp_msgs_py"],
    "grasp_perception_node": ["grasp_msgs_py"],
    "grasp_policy_node": ["grasp_msgs_py", "grasp_perception_node"],
    "grasp_learning": [
        "grasp_msgs_py",
        "grasp_sim_node",
        "grasp_perception_node",
        "grasp_policy_node",
    ],
}
CONSOLE_SCRIPTS = {
    "grasp_msgs_py": ["grasp_topic", "grasp_launch"],
    "grasp_sim_node": ["sim_node", "render_scene"],
    "grasp_perception_node": ["perception_node"],
    "grasp_policy_node": ["policy_node", "inject_disturbance"],
    "grasp_learning": ["grasp_train", "grasp_eval", "grasp_plot", "baseline_search"],
}
PACKAGES = list(SIBLINGS)


def _exec_depends(pkg: str) -> set[str]:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend") if e.text}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_manifest(pkg: str) -> None:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    assert root.findtext("export/build_type") == "ament_python"
    deps = _exec_depends(pkg)
    assert set(SIBLINGS[pkg]) <= deps, f"{pkg} must depend on {SIBLINGS[pkg]}"
    assert {"rclpy", "python3-numpy"} <= deps
    # no stray dependency on a workspace package outside the declared graph
    assert not (deps & set(PACKAGES)) - set(SIBLINGS[pkg])
    assert "python3-pytest" in {e.text for e in root.iter("test_depend")}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_setup_cfg_and_marker(pkg: str) -> None:
    cfg = configparser.ConfigParser()
    cfg.read(SRC / pkg / "setup.cfg")
    assert cfg.get("develop", "script_dir") == f"$base/lib/{pkg}"
    assert cfg.get("install", "install_scripts") == f"$base/lib/{pkg}"
    assert (SRC / pkg / "resource" / pkg).is_file()
    assert (SRC / pkg / "setup.py").is_file()


def test_colcon_meta_names_the_packages() -> None:
    meta = json.loads((REPO / "colcon.meta").read_text())
    assert set(meta["names"]) == set(PACKAGES)


def _colcon(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    colcon = VENV_BIN / "colcon"
    assert colcon.exists(), "colcon is not installed in .venv: run scripts/setup.sh"
    env = dict(os.environ, COLCON_HOME=str(tmp / "colcon_home"), PYTHONDONTWRITEBYTECODE="1")
    # cwd is the repo root so ./colcon.meta is honoured; every output base points into tmp
    return subprocess.run(
        [str(colcon), "--log-base", str(tmp / "log"), *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


@pytest.mark.slow
def test_colcon_build_installs_executables(tmp_path: Path) -> None:
    # builds from the packaging files alone: the node modules need not exist (nothing is imported)
    listed = _colcon("list", "--base-paths", "src", tmp=tmp_path)
    assert listed.returncode == 0, listed.stderr
    for pkg in PACKAGES:
        assert f"{pkg}\tsrc/{pkg}\t(ros.ament_python)" in listed.stdout, listed.stdout
    info = _colcon("info", "--base-paths", "src", tmp=tmp_path)
    assert info.returncode == 0, info.stderr
    assert info.stdout.count("pytest-args:") == len(PACKAGES), "colcon.meta not honoured"

    preexisting = {n for n in ("build", "install", "log") if (REPO / n).exists()}
    install = tmp_path / "install"
    result = _colcon(
        "build",
        "--base-paths",
        "src",
        "--build-base",
        str(tmp_path / "build"),
        "--install-base",
        str(install),
        "--event-handlers",
        "console_direct-",
        tmp=tmp_path,
    )
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    assert "doesn't explicitly install" not in out, out  # marker and manifest are installed
    for pkg, exes in CONSOLE_SCRIPTS.items():
        prefix = install / pkg
        for exe in exes:
            path = prefix / "lib" / pkg / exe
            assert path.is_file(), f"missing {path}"
            assert path.stat().st_mode & stat.S_IXUSR, f"not executable: {path}"
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (prefix / "share" / pkg / "package.xml").is_file()
    for name in {"build", "install", "log"} - preexisting:  # nothing left in the repo
        assert not (REPO / name).exists(), f"colcon left {name}/ in the repo"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_venv_has_console_scripts(pkg: str) -> None:
    for exe in CONSOLE_SCRIPTS[pkg]:
        assert (VENV_BIN / exe).is_file(), f".venv/bin/{exe} missing: run scripts/setup.sh"
