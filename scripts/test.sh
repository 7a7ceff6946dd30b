#!/usr/bin/env bash
# Run the test suite: set up (idempotent, fast when nothing changed), then pytest with localhost DDS.
# Slow tests (@pytest.mark.slow) are deselected unless CI=true or QDP_TEST_ALL=1.
# Extra arguments go to pytest: `bash scripts/test.sh -k config`, `bash scripts/test.sh -m ros`,
# `bash scripts/test.sh tests/test_infra_dds.py` (a path argument replaces the default `tests`).
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/env.sh"

select_args=()
if [[ "${CI:-}" != "true" && "${QDP_TEST_ALL:-}" != "1" ]]; then
  select_args=(-m "not slow")  # a later -m given on the command line takes precedence
  echo "[test] deselecting slow tests (CI=true or QDP_TEST_ALL=1 runs them)"
fi

# pytest runs `tests` plus any path given: with both, a path would not narrow the run.
target=(tests)
for arg in "$@"; do
  if [[ "$arg" != -* && -e "${arg%%::*}" ]]; then target=(); break; fi
done

rc=0
.venv/bin/python -m pytest "${target[@]}" "${select_args[@]}" "$@" || rc=$?
if ((rc == 5)); then
  echo "[test] ERROR: pytest collected no tests (exit code 5); check the arguments and the -m/-k selection" >&2
  exit 1
fi
exit "$rc"
