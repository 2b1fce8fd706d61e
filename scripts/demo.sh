#!/usr/bin/env bash
# The main job: set up what it needs (scripts/setup.sh main: rpdhmm and its
# robot extra), then run the paper's experiment on the embedded demonstrator
# and write the report to out/demo/ (or to $1).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh main
OUT="${1:-out/demo}"
.venv/bin/rpdhmm demo --out "$OUT"
echo "The report is in $OUT/report.md (and $OUT/report.html)."
