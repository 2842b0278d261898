#!/usr/bin/env bash
# Set up, then run every test (unit, property, install-tree, lint).
# Extra arguments go to pytest, e.g. ./run_tests.sh -k geometry
set -eo pipefail
cd "$(dirname "$0")"
source tools/setup.sh
exec python -m pytest test "$@"
