#!/usr/bin/env bash
# Install a Raycal wheel into a fresh virtual environment outside the source tree and run
# `raycal --self-test` there:  installer/try_wheel.sh dist/raycal-X-py3-none-any.whl [BUILD_VENV]
#
# The fresh venv gets no dependencies from PyPI: a .pth file adds the build venv's
# site-packages (numpy, Qt, VTK, OpenCV …) after its own. Python does not run the .pth
# files of a directory added that way, so the build venv's editable Raycal stays off
# and `import app` finds the wheel's copy; the self-test's first line names where it
# was imported from, and this script fails unless that is inside the fresh venv.
set -euo pipefail
wheel=$(realpath "$1")
build_venv=$(realpath "${2:-.venv}")
tmp=$(mktemp -d "${TMPDIR:-/tmp}/raycal-wheel-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
python_bin="$build_venv/bin/python"
"$python_bin" -m venv --without-pip "$tmp/venv"
# pip of the build venv installs into the fresh one; the .pth comes after, so pip sees
# an empty environment and installs the wheel's files only (no dependency, nothing else)
"$python_bin" -m pip --python "$tmp/venv/bin/python" install --quiet --no-deps --no-index "$wheel"
site_of() { "$1" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'; }
site_of "$build_venv/bin/python" > "$(site_of "$tmp/venv/bin/python")/zz-raycal-build-deps.pth"
cd "$tmp"
env -u PYTHONPATH QT_QPA_PLATFORM=offscreen "$tmp/venv/bin/raycal" --version
env -u PYTHONPATH QT_QPA_PLATFORM=offscreen "$tmp/venv/bin/raycal" --self-test | tee self-test.log
grep -q "imported from $tmp/venv/" self-test.log || {
  echo "try_wheel: the self-test did not run the installed wheel (see its first line)" >&2; exit 1; }
