#!/usr/bin/env bash
# Set up a virtual environment (once) and run the whole test suite.
# Usage: scripts/test.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${CAUDAL_VENV:-.venv}
if [[ ! -x $VENV/bin/python ]]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -e ".[test]"
set +e
"$VENV/bin/python" -m pytest "$@"
rc=$?
set -e
case $rc in
  0) echo "tests: all passed" ;;
  5) echo "tests: pytest collected no tests - that is a failure here"; exit 1 ;;
  *) echo "tests: pytest exited $rc"; exit "$rc" ;;
esac
