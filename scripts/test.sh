#!/usr/bin/env bash
# Run the whole test suite (sets up .venv on first use). Extra args go to pytest;
# without any, the lint, format and type checks run first (what CI runs), and the
# tests run on two worker processes, a test file on one worker (its module fixtures
# made once), so that the suite takes about half the time on two cores.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
if [[ $# -eq 0 ]]; then
  ruff check --quiet . || { echo "error: ruff check found problems (ruff check --fix . fixes many)" >&2; exit 1; }
  ruff format --check --quiet . || { echo "error: files not formatted (run: ruff format .)" >&2; exit 1; }
  python scripts/typecheck.py
  python scripts/check_imports.py
  exec python -m pytest -n 2 --dist loadfile
fi
exec python -m pytest "$@"
