# Sourced by the other scripts: make sure .venv exists and holds the project.
# torch is installed first, pinned to the CPU build on the machines' disk, so
# that resolving the project never pulls a multi-GB CUDA build.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PY="${PYTHON:-python3}"
VENV="$ROOT/.venv"
STAMP="$VENV/.mimic-installed"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [[ ! -x "$VENV/bin/python" ]]; then
  echo "setting up $VENV (first run only) ..." >&2
  "$PY" -m venv "$VENV"
fi
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "$want" ]]; then
  echo "installing the project into $VENV (log: $VENV/pip-install.log) ..." >&2
  if ! { "$VENV/bin/python" -m pip install -q --upgrade pip &&
         "$VENV/bin/python" -m pip install -q "torch==2.13.0" &&
         "$VENV/bin/python" -m pip install -q -e ".[test]"; } >"$VENV/pip-install.log" 2>&1; then
    tail -n 30 "$VENV/pip-install.log" >&2
    echo "error: installing the project failed (full log: $VENV/pip-install.log)" >&2
    exit 1
  fi
  echo "$want" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
