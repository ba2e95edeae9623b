#!/usr/bin/env bash
# The README's main command: set up ./.venv, then run the demo on the embedded synthetic world.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/env.sh"
VENV="${SIMMF_VENV:-$ROOT/.venv}"
cd "$ROOT"
"$VENV/bin/simmf" demo --out "${1:-runs/demo}"
