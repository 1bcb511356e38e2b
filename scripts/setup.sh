#!/usr/bin/env bash
# One-time (and idempotent) setup: system libraries, .venv with the pinned requirements, and the
# six ament_python packages installed editable into .venv so their executables are on its PATH.
# Re-running is quick: each step is skipped when its stamp/check says it is already done.
set -euo pipefail

REPO="$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

VENV="$REPO/.venv"
PACKAGES=(grasp_msgs_py grasp_sim_node grasp_perception_node grasp_policy_node grasp_learning grasp_bringup)
APT_PACKAGES=(libusb-1.0-0 libosmesa6)  # libusb: open3d; OSMesa: MuJoCo's software GL fallback

log() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

# sha256 over the given files' names and contents (missing ones hash as empty), for the stamps
hash_files() {
    local f
    for f in "$@"; do
        printf '%s\n' "$f"
        cat -- "$f" 2>/dev/null || true
    done | sha256sum | cut -d' ' -f1
}

# --- 1. python3.11 -----------------------------------------------------------------------------
PYTHON="$(command -v python3.11 || true)"
[[ -n "$PYTHON" ]] || die "python3.11 not found on PATH; install Python 3.11 (e.g. apt-get install python3.11 python3.11-venv) and re-run."

# --- 2. system libraries -----------------------------------------------------------------------
missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
    SUDO=()
    if [[ "$(id -u)" -ne 0 ]]; then
        command -v sudo >/dev/null || die "need root or sudo to install: ${missing[*]}"
        SUDO=(sudo)
    fi
    export DEBIAN_FRONTEND=noninteractive
    # refresh the package lists only when they are absent or cannot resolve a package
    for p in "${missing[@]}"; do
        if ! apt-cache show "$p" >/dev/null 2>&1; then
            log "apt-get update"
            ${SUDO[@]+"${SUDO[@]}"} apt-get update -q
            break
        fi
    done
    log "apt-get install ${missing[*]}"
    ${SUDO[@]+"${SUDO[@]}"} apt-get install -y -q --no-install-recommends "${missing[@]}"
else
    log "system libraries present: ${APT_PACKAGES[*]}"
fi

# --- 3. virtual environment --------------------------------------------------------------------
if [[ -x "$VENV/bin/python" ]]; then
    have="$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    [[ "$have" == "3.11" ]] || die ".venv uses Python $have, not 3.11; remove .venv and re-run."
    log ".venv exists ($("$VENV/bin/python" --version 2>&1))"
else
    log "creating .venv with $PYTHON"
    "$PYTHON" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check)

# serialise concurrent runs (several shells may call setup.sh at once)
if command -v flock >/dev/null; then
    exec 9>"$VENV/.setup.lock"
    flock 9
fi

# --- 4. requirements ---------------------------------------------------------------------------
REQ_STAMP="$VENV/.requirements.sha256"
req_hash="$(hash_files requirements.txt)-$("$VENV/bin/python" -V 2>&1)"
if [[ -f "$REQ_STAMP" && "$(cat "$REQ_STAMP")" == "$req_hash" ]]; then
    log "requirements.txt unchanged since last install: skipped"
else
    log "pip install -r requirements.txt"
    "${PIP[@]}" install -q -r requirements.txt  # -q: warnings and errors only
    printf '%s\n' "$req_hash" >"$REQ_STAMP"
fi

# --- 5. workspace packages (editable) ----------------------------------------------------------
# Code changes need no reinstall (editable); the packaging files (entry points) and the data
# files copied into .venv/share (package.xml, config/*.yaml, launch/*.py) do.
PKG_STAMP="$VENV/.packages.sha256"
pkg_files=()
shopt -s nullglob
for p in "${PACKAGES[@]}"; do
    pkg_files+=("src/$p/setup.py" "src/$p/setup.cfg" "src/$p/package.xml")
    pkg_files+=("src/$p"/config/*.yaml "src/$p"/launch/*.py)
done
shopt -u nullglob
pkg_hash="$(hash_files "${pkg_files[@]}")"
installed() {  # are all six distributions registered in .venv?
    "$VENV/bin/python" -c 'import importlib.metadata as m, sys; [m.distribution(p) for p in sys.argv[1:]]' \
        "${PACKAGES[@]}" 2>/dev/null
}
if [[ -f "$PKG_STAMP" && "$(cat "$PKG_STAMP")" == "$pkg_hash" ]] && installed; then
    log "workspace packages already installed editable: skipped"
else
    editable=()
    for p in "${PACKAGES[@]}"; do
        [[ -f "src/$p/setup.py" ]] || die "src/$p/setup.py is missing"
        editable+=(-e "src/$p")
    done
    log "pip install --no-deps --no-build-isolation ${editable[*]}"
    # (silences setuptools' boilerplate "Editable installation" warning, once per package)
    PYTHONWARNINGS="ignore::UserWarning" \
        "${PIP[@]}" install -q --no-deps --no-build-isolation "${editable[@]}"
    printf '%s\n' "$pkg_hash" >"$PKG_STAMP"
fi

log "done: activate with 'source .venv/bin/activate' (or call .venv/bin/<exe> directly)"
