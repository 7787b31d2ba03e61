#!/usr/bin/env bash
# The test suite: sets up .venv with the rl and dev extras, then runs pytest from the repo root.
#     bash scripts/test.sh [PYTEST_ARGS...]    # e.g. -m "not slow", -k cli, tests/sim
# Exits non-zero when a test fails and also when no test ran (pytest's exit code 5).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh" "rl,dev"
status=0
"$VENV/bin/python" -m pytest "$@" || status=$?
if [[ $status -eq 5 ]]; then
    echo "test.sh: error: pytest collected no tests" >&2
    exit 1
fi
exit "$status"
