#!/usr/bin/env bash
# Set up (if needed) and run every check of the project: ruff, mypy, import-linter, pytest.
# Works on a fresh machine with only python3. Extra arguments go to pytest. By default
# pytest leaves out the tests marked `slow` and `e2e` (pyproject's addopts: the fast lane);
# `bash scripts/check.sh -m "slow or e2e"` runs only those; .ci/run runs both lanes.
# pytest runs in two worker processes (the machine of record has 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'
echo "== ruff";          .venv/bin/ruff check src tests benchmarks
echo "== mypy";          .venv/bin/mypy
echo "== import-linter"; .venv/bin/lint-imports
# Two pytest workers (pytest-xdist), one test file each at a time: module fixtures are built once.
echo "== pytest";        .venv/bin/python -m pytest -q -n 2 --dist loadfile --doctest-modules --doctest-glob=README.md \
                           src/uavcert tests README.md "$@"
