#!/usr/bin/env bash
# Create or refresh the project's virtual environment in ./.venv.
# torch==2.13.0 (CPU wheel) goes in first so that nothing later pulls a CUDA build.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SIMMF_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[simmf] creating virtual environment in $VENV"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null
if ! "$VENV/bin/python" -c "import torch, sys; sys.exit(0 if torch.__version__.startswith('2.13.0') else 1)" 2>/dev/null; then
  echo "[simmf] installing torch==2.13.0 (CPU)"
  "$VENV/bin/python" -m pip install -q torch==2.13.0
fi
echo "[simmf] installing simmf with all dataset extras and dev tools"
"$VENV/bin/python" -m pip install -q -e "$ROOT[all,dev]"
"$VENV/bin/python" -m pip check
