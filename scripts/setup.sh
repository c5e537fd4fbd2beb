#!/usr/bin/env bash
# Idempotent set-up: Debian packages, a venv from the Python that Debian's python3-openvdb
# is built for (3.11 on Debian 12, 3.13 on Debian 13) with the pinned stack, and Debian's
# pyopenvdb exposed into it.  A second run installs nothing.
#   scripts/setup.sh          what running needs (make demo)
#   scripts/setup.sh --tests  and the reference tools the tests run (make test): OpenVDB's
#                             level-set check (built with g++), Khronos' glTF validator
#                             (npm) and headless Chromium (report.html)
set -euo pipefail
TESTS=""; [ "${1:-}" = "--tests" ] && TESTS=1
cd "$(dirname "$0")/.."
VENV=.venv
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
updated=""
apt_install() {
  echo "setup: installing Debian packages: $*"
  [ -n "$updated" ] || { $SUDO apt-get update -q; updated=1; }
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "$@"
}

need=()
dpkg -s python3-openvdb >/dev/null 2>&1 || need+=(python3-openvdb)
# the shared libraries pymeshlab's wheel loads but does not bundle (a minimal Debian lacks them)
pkgs=(libgl1 libopengl0 libx11-6 libxcb1 libfontconfig1 libfreetype6 libgpg-error0)
# tests only: OpenVDB's headers and g++ (the tests build OpenVDB's own level-set check,
# scripts/vdb_check.cpp) and Chromium (the tests open report.html in it, headless)
[ -z "$TESTS" ] || pkgs+=(libopenvdb-dev libboost-dev g++ chromium)
for p in "${pkgs[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || need+=("$p")
done
[ ${#need[@]} -eq 0 ] || apt_install "${need[@]}"

# the Python the bindings are built for: pyopenvdb.cpython-3XY-<arch>.so
SO=$(ls /usr/lib/python3/dist-packages/pyopenvdb.cpython-3*.so 2>/dev/null | head -n 1)
[ -n "$SO" ] || { echo "setup: python3-openvdb installed no pyopenvdb module in /usr/lib/python3/dist-packages" >&2; exit 1; }
tag=$(basename "$SO" | sed -E 's/^pyopenvdb\.cpython-3([0-9]+)-.*/\1/')
PYTHON=/usr/bin/python3.$tag
dpkg -s "python3.$tag-venv" >/dev/null 2>&1 || apt_install "python3.$tag-venv"
[ -x "$PYTHON" ] || { echo "setup: $SO is built for Python 3.$tag, but there is no $PYTHON" >&2; exit 1; }
if [ -x "$VENV/bin/python" ] && [ "$("$VENV/bin/python" -c 'import sys; print(sys.version_info[1])')" != "$tag" ]; then
  echo "setup: $VENV is not Python 3.$tag (what python3-openvdb is built for); making it again"
  rm -rf "$VENV"
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV from $PYTHON"
  "$PYTHON" -m venv "$VENV"
fi

stamp="$VENV/.requirements.sha"
want=$(cat requirements.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup: installing pinned Python packages"
  "$VENV/bin/pip" install -q --disable-pip-version-check -r requirements.txt
  "$VENV/bin/pip" install -q --disable-pip-version-check --no-deps -e .
  echo "$want" > "$stamp"
fi

site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
if [ ! -e "$site/$(basename "$SO")" ]; then
  ln -sf "$SO" "$site/"
fi
"$VENV/bin/python" -c 'import numpy, pyopenvdb; g = pyopenvdb.FloatGrid(); g.copyFromArray(numpy.ones((2, 2, 2), numpy.float32)); assert g.activeVoxelCount() == 8' \
  || { echo "setup: pyopenvdb does not work with the NumPy in $VENV" >&2; exit 1; }
# Khronos' glTF validator (npm), which the tests run on our GLB files; skipped (and
# those tests with it) where there is no npm
if [ -n "$TESTS" ] && command -v npm >/dev/null 2>&1 && [ ! -f .tools/node_modules/gltf-validator/package.json ]; then
  echo "setup: installing gltf-validator (npm) into .tools/"
  npm install --silent --no-audit --no-fund --prefix .tools gltf-validator@2.0.0-dev.3.10 >/dev/null 2>&1 \
    || echo "setup: could not install gltf-validator; the GLB validator tests will be skipped" >&2
fi
# OpenVDB's tools::checkLevelSet as a small program, which the tests run on our .vdb files
if [ -n "$TESTS" ] && { [ ! -x .tools/vdb_check ] || [ scripts/vdb_check.cpp -nt .tools/vdb_check ]; }; then
  echo "setup: building .tools/vdb_check (OpenVDB's level-set check)"
  mkdir -p .tools
  g++ -O1 -std=c++17 scripts/vdb_check.cpp -o .tools/vdb_check -lopenvdb -ltbb -lpthread \
    || echo "setup: could not build .tools/vdb_check; the .vdb check tests will be skipped" >&2
fi
# the package's bytecode, up to date (an editable install compiles nothing, and where
# PYTHONDONTWRITEBYTECODE is set every command would compile its 68 modules again:
# 0.06-0.13 s a process here); quick when nothing changed
"$VENV/bin/python" -m compileall -q volcsg volcsg_entry
# the numba kernels compiled (about 66 s on a fresh install with two cores, 96 s on one) or loaded, once: again only
# when a module changed since (the marker is volcsg.warmup's)
marker=volcsg/__pycache__/kernels.warm
if [ ! -f "$marker" ] || [ -n "$(find volcsg -name '*.py' -newer "$marker" -print -quit)" ]; then
  echo "setup: compiling volcsg's kernels (about 66 s on two cores, 96 s on one)"
  "$VENV/bin/python" -m volcsg.warmup
fi
