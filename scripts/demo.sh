#!/usr/bin/env bash
# One command for a newcomer: set up on a fresh machine, then run the simulated closed-loop demo.
# Extra arguments go to `activevital demo` (e.g. --paradigm proximity --speed 4 --json).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh runtime
. .venv/bin/activate
exec activevital demo "$@"
