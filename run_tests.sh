#!/usr/bin/env bash
# Set up, then run every test (unit, property, install-tree, lint).
# Extra arguments go to pytest, e.g. ./run_tests.sh -k geometry, or
# ./run_tests.sh test/test_lint.py for one file (without one, pytest runs
# setup.cfg's testpaths, test/).
set -eo pipefail
cd "$(dirname "$0")"
tools/setup.sh
source tools/env.sh
exec python -m pytest "$@"
