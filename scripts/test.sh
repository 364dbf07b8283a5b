#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite plus the linter.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --with-browser
.venv/bin/ruff check .
# pytest exits 5 when it collects nothing: that is a failure too.
.venv/bin/python -m pytest -q -p no:dash "$@"
