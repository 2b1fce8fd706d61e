#!/usr/bin/env bash
# Set up rpdhmm on a Debian 12 or 13 machine: the Debian packages it builds
# against (apt-get, when any is missing), a virtual environment in .venv, and
# rpdhmm itself installed there with its test, robot and benchmark extras.
# Safe to run again: it installs only what is missing and rebuilds incrementally.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  g++ libeigen3-dev libsuitesparse-dev libgtest-dev
  liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev
)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
VPIP=(.venv/bin/python -m pip --disable-pip-version-check -q)
"${VPIP[@]}" install --upgrade pip
# The build tools at the versions the committed stubs (python/rpdhmm/_core.pyi)
# were generated with.
"${VPIP[@]}" install "scikit-build-core>=0.10" "pybind11==3.1.0" ninja "cmake>=3.18"
# The project's own environment is built for this machine's CPU
# (RPDHMM_NATIVE=0 for a portable build); a plain `pip install .` is portable.
NATIVE="${RPDHMM_NATIVE:-1}"
[ "$NATIVE" = "1" ] && NATIVE=ON || NATIVE=OFF
echo "setup: building and installing rpdhmm into .venv (native CPU code: $NATIVE)"
"${VPIP[@]}" install --no-build-isolation -Cbuild-dir=build/python \
  -Ccmake.define.RPDHMM_NATIVE="$NATIVE" ".[test,robot,robots,bench,dev]"
echo "setup: done ($(.venv/bin/python -c 'import rpdhmm; print("rpdhmm", rpdhmm.__version__)'))"
