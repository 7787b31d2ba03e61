#!/usr/bin/env bash
# The test suite: sets up .venv with the rl, dev and docs extras and runs pytest from the repo root,
# then sets up .venv-ray (the ray extra, pinned by constraints-ray.txt: gymnasium 1.2.2, which
# ray[rllib] requires) and runs there the tests of the Ray backend and the env tests that the
# other gymnasium version could break (RAY_TESTS below), and tests/test_dependencies.py on the
# ray extra (a broken Ray fails there instead of skipping the Ray tests).
#     bash scripts/test.sh [PYTEST_ARGS...]    # e.g. -m "not slow", -k cli, tests/sim
# With PYTEST_ARGS only the main venv's run takes them, and the Ray venv is left alone;
# CROPNAV_SKIP_RAY=1 skips the Ray venv in any case.
# Exits non-zero when a test fails and also when no test ran (pytest's exit code 5).
set -euo pipefail
RAY_TESTS=(tests/ray_backend tests/envs/test_env.py tests/envs/test_vector.py tests/envs/test_minari.py
    tests/test_ecosystem.py tests/test_doc_blocks.py::test_the_block_of_an_extra_runs_on_its_own)

run_pytest() {
    local python=$1 status=0
    shift
    "$python" -m pytest "$@" || status=$?
    if [[ $status -eq 5 ]]; then
        echo "test.sh: error: pytest collected no tests" >&2
        return 1
    fi
    return "$status"
}

source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh" "rl,dev,docs"
status=0
run_pytest "$VENV/bin/python" "$@" || status=$?
if [[ $# -eq 0 && ${CROPNAV_SKIP_RAY:-0} != 1 ]]; then
    printf '\n[test.sh] the Ray backend, in .venv-ray (gymnasium 1.2.2)\n' >&2
    source scripts/_venv.sh "rl,dev,ray" .venv-ray constraints-ray.txt
    CROPNAV_TEST_EXTRAS=ray run_pytest "$VENV/bin/python" "${RAY_TESTS[@]}" tests/test_dependencies.py \
        || status=$?
fi
exit "$status"
