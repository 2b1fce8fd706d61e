#!/usr/bin/env bash
# Regenerate python/rpdhmm/_core.pyi from the installed extension
# (pybind11-stubgen, in the dev extra). tests/python/test_stubs.py checks that
# the committed stubs are current.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
out="$(mktemp -d)"
"$PY" -m pybind11_stubgen rpdhmm._core -o "$out" >/dev/null
cp "$out/rpdhmm/_core.pyi" python/rpdhmm/_core.pyi
rm -rf "$out"
echo "wrote python/rpdhmm/_core.pyi"
