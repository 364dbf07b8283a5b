#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite plus the linter.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --with-browser
.venv/bin/ruff check .
# pytest exits 5 when it collects nothing: that is a failure too. Two workers (pytest-xdist):
# 6.2 minutes on 2 cores where one takes 10; `-n 0` after the script runs it in one process.
.venv/bin/python -m pytest -q -p no:dash -n 2 "$@"
