#!/usr/bin/env bash
# Set up a checkout: .venv with the pinned dependencies, then colcon build of
# this package into ./install and its compiled kernels (tools/build_kernels.py).
# Safe to run again; it reinstalls only when requirements.txt or
# constraints.txt changed, and recompiles only when the kernels' sources did.
# Run it (tools/setup.sh), do not source it: it stops at the first error.
# Then ". tools/env.sh" puts the built package in the calling shell's
# environment.
set -eo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"

supported='import sys; sys.exit(not (3, 10) <= sys.version_info[:2] <= (3, 12))'
python=${PYTHON:-}
if [ -z "$python" ]; then
  for candidate in python3.11 python3 python3.12 python3.10; do
    if "$candidate" -c "$supported" >/dev/null 2>&1; then python=$candidate; break; fi
  done
fi
if [ -z "$python" ] || ! "$python" -c "$supported" >/dev/null 2>&1; then
  echo "setup: no CPython 3.10-3.12 found (the ROS 2 Jazzy wheels need one); set PYTHON=" >&2
  exit 1
fi

if [ ! -x .venv/bin/python ]; then
  if ! "$python" -m venv .venv 2>/dev/null; then
    rm -rf .venv
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      echo "setup: installing Debian's venv module for $python" >&2
      apt-get update -qq && apt-get install -y -qq "$("$python" -c 'import sys; print(f"python3.{sys.version_info[1]}-venv")')"
      "$python" -m venv .venv
    else
      echo "setup: '$python -m venv' failed; on Debian: sudo apt-get install python3-venv" >&2
      exit 1
    fi
  fi
fi

stamp=".venv/.installed-$(cat requirements.txt constraints.txt | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  echo "setup: installing pinned dependencies into .venv" >&2
  .venv/bin/python -m pip install --quiet --disable-pip-version-check \
    -r requirements.txt -c constraints.txt
  rm -f .venv/.installed-*
  touch "$stamp"
fi

export AMENT_PREFIX_PATH="$repo/.venv"
echo "setup: colcon build" >&2
mkdir -p log
if ! .venv/bin/colcon --log-base log build --base-paths . --build-base build \
    --install-base install >log/colcon-build.txt 2>&1; then
  cat log/colcon-build.txt >&2
  echo "setup: colcon build failed" >&2
  exit 1
fi
# The model's kernels, compiled ahead of time into the install tree (only
# when its source changed), so that the first run of an executable is no slower
# than the next.
# shellcheck disable=SC1091
(source tools/env.sh && python tools/build_kernels.py)
