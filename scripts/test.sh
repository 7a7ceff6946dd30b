#!/usr/bin/env bash
# Run the test suite: set up (idempotent, fast when nothing changed), then pytest with localhost DDS.
# Slow tests (@pytest.mark.slow) are deselected unless CI=true or QDP_TEST_ALL=1.
# Extra arguments go to pytest: `bash scripts/test.sh -k config`, `bash scripts/test.sh -m ros`,
# `bash scripts/test.sh tests/test_infra_dds.py` (a path argument replaces the default `tests`; a test path that does
# not exist is refused with exit code 2; pytest's own option errors are pytest's, exit code 4).
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/env.sh"

select_args=()
if [[ "${CI:-}" != "true" && "${QDP_TEST_ALL:-}" != "1" ]]; then
  select_args=(-m "not slow")  # a later -m given on the command line takes precedence
  echo "[test] deselecting slow tests (CI=true or QDP_TEST_ALL=1 runs them)"
fi

# pytest runs `tests` plus any path given: with both, a path would not narrow the run. An argument that names a
# test file or directory (ends in .py, holds ::, or starts with tests/) must exist: one line, exit code 2.
target=(tests)
for arg in "$@"; do
  if [[ "$arg" != -* && -e "${arg%%::*}" ]]; then target=(); continue; fi
  if [[ "$arg" != -* && ( "$arg" == *.py || "$arg" == *::* || "$arg" == tests/* ) ]]; then
    echo "test.sh: error: ${arg%%::*} is not allowed (it does not exist); expected a test file or directory" \
      "(e.g. tests/test_infra_config.py) or a pytest option" >&2
    exit 2
  fi
done

rc=0
.venv/bin/python -m pytest "${target[@]}" "${select_args[@]}" "$@" || rc=$?
if ((rc == 5)); then
  echo "[test] ERROR: pytest collected no tests (exit code 5); check the arguments and the -m/-k selection" >&2
  exit 1
fi
exit "$rc"
