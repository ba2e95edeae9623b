#!/usr/bin/env bash
# The README's test command: set up ./.venv, then lint, type-check and run the test suite.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/env.sh"
VENV="${SIMMF_VENV:-$ROOT/.venv}"
cd "$ROOT"
echo "[simmf] ruff"
"$VENV/bin/ruff" check src tests benchmarks
echo "[simmf] mypy"
"$VENV/bin/mypy"
echo "[simmf] pytest"
"$VENV/bin/python" -m pytest "$@"
