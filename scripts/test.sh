#!/usr/bin/env bash
# Set up if needed, then run the test suite (fast default; pass -m slow or -m "" for more).
# Fails when pytest collected no test (exit 5).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [[ $rc -eq 5 ]]; then
  echo "[test] pytest ran no test: failing" >&2
  exit 1
fi
exit $rc
