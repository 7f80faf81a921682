#!/usr/bin/env bash
# Set up .venv with the test extra (once) and run the whole test suite.
# Usage: scripts/test.sh [pytest args...]     e.g. scripts/test.sh -k "vcan or socketcan"
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh test
set +e
"${CAUDAL_VENV:-.venv}/bin/python" -m pytest "$@"
rc=$?
set -e
case $rc in
  0) echo "tests: all passed" ;;
  5) echo "tests: pytest collected no tests - that is a failure here" >&2; exit 1 ;;
  *) echo "tests: pytest exited $rc" >&2; exit "$rc" ;;
esac
