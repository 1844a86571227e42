#!/usr/bin/env bash
# Set up (if needed) and run every check of the project: ruff, mypy, import-linter, pytest.
# Works on a fresh machine with only python3. Extra arguments go to pytest
# (e.g. `bash scripts/check.sh -m slow` for the slow checks).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'
echo "== ruff";          .venv/bin/ruff check src tests benchmarks
echo "== mypy";          .venv/bin/mypy
echo "== import-linter"; .venv/bin/lint-imports
echo "== pytest";        .venv/bin/python -m pytest -q --doctest-modules src/uavcert tests "$@"
