#!/usr/bin/env bash
# One command: set up everything the tests need on a fresh machine, lint, type-check and run the suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh dev
. .venv/bin/activate
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
ruff check .
ruff format --check .
scripts/typecheck.sh
python -m pytest -q -p no:cacheprovider "$@"
