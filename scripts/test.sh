#!/usr/bin/env bash
# Set up (idempotent) and run every test: lint, the pure-core unit tests and the integration
# tests that start the node graph as processes over DDS.
#   bash scripts/test.sh [pytest args...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
# shellcheck source=env.sh
source "$root/scripts/env.sh"
cd "$root"
echo '[test] ruff check' >&2
ruff check --quiet .
echo '[test] pytest' >&2
# In CI (CI=true) without a marker expression of the caller's: everything but the tests marked
# slow, except the smoke campaign (slow + campaign), which CI runs end to end.
if [ "${CI:-}" = true ] && ! printf '%s\n' "$@" | grep -qx -- '-m'; then
    set -- -m 'not slow or campaign' "$@"
fi
# Coverage of the src packages in the pytest process, a terminal table at the end (.coveragerc
# says what is measured); FOURWIA_COVERAGE=0 runs without it (measured: the in-process unit
# tests took 1.7x as long traced (31 s vs 19 s); the graph tests' node processes are not traced).
if [ "${FOURWIA_COVERAGE:-1}" != 0 ]; then
    set -- --cov --cov-config="$root/.coveragerc" --cov-report=term "$@"
fi
exec python -m pytest "$@"
