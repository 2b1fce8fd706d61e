#!/usr/bin/env bash
# Set up rpdhmm on a Debian 12 or 13 machine: the Debian packages it builds
# against (apt-get, when any is missing), a virtual environment in .venv, and
# rpdhmm itself installed there.
#
#   bash scripts/setup.sh main    what `rpdhmm demo` needs: rpdhmm and its
#                                 robot extra (Pinocchio, scipy, matplotlib)
#   bash scripts/setup.sh test    (default) also the test, benchmark and
#                                 development extras, the C++ test packages,
#                                 and the C++ tests in the same build
#
# Safe to run again: it installs only what is missing and rebuilds
# incrementally. PYTHON=python3.12 picks another interpreter for a new .venv;
# RPDHMM_NATIVE=0 builds portable code instead of code for this CPU.
set -euo pipefail
cd "$(dirname "$0")/.."

PROFILE="${1:-test}"
case "$PROFILE" in
  main)
    APT_PACKAGES=(g++ libeigen3-dev libsuitesparse-dev)
    EXTRAS=(robot)
    TESTS=OFF
    ;;
  test)
    APT_PACKAGES=(g++ libeigen3-dev libsuitesparse-dev libgtest-dev
                  liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev)
    EXTRAS=(robot robots test bench dev)
    TESTS=ON
    ;;
  *)
    echo "setup: expected 'main' or 'test', got '$PROFILE'" >&2
    exit 2
    ;;
esac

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
VPY=.venv/bin/python
VPIP=("$VPY" -m pip --disable-pip-version-check -q)
"${VPIP[@]}" install --upgrade pip

# The build tools, at the versions the committed stubs (python/rpdhmm/_core.pyi)
# were generated with. They are installed into .venv (not into a throw-away
# isolated environment) because rpdhmm is built without build isolation below.
echo "setup: installing the build tools (scikit-build-core, pybind11, ninja, cmake)"
"${VPIP[@]}" install "scikit-build-core>=0.10" "pybind11==3.1.0" ninja "cmake>=3.18"

# rpdhmm itself. --no-build-isolation: the build directory build/python is kept
# between runs, so a second set-up recompiles only what changed; that needs
# the same build tools every time, the ones in .venv. --no-deps: only rpdhmm
# is built this way; its dependencies are installed in the next step, each
# from a wheel or in its own isolated build environment.
# RPDHMM_NATIVE: code for this machine's CPU (AVX2/FMA where present); results
# are bit-identical run to run and thread to thread either way (docs/reliability.md).
# RPDHMM_BUILD_TESTS: the test set-up builds the C++ tests in the same build
# directory, so the library is compiled once for pytest and ctest.
NATIVE="${RPDHMM_NATIVE:-1}"
[ "$NATIVE" = "1" ] && NATIVE=ON || NATIVE=OFF
mkdir -p build
LOG=build/python-install.log
echo "setup: building rpdhmm into .venv (native CPU code: $NATIVE, C++ tests: $TESTS); log in $LOG"
set +e
"$VPY" -m pip --disable-pip-version-check install -v --no-build-isolation --no-deps \
  -Cbuild-dir=build/python -Ccmake.define.RPDHMM_NATIVE="$NATIVE" \
  -Ccmake.define.RPDHMM_BUILD_TESTS="$TESTS" . > "$LOG" 2>&1 &
pip_pid=$!
# Progress: the compiler steps (ninja's [done/total] lines) as they finish.
tail -n +1 -f "$LOG" --pid="$pip_pid" 2>/dev/null \
  | grep --line-buffered -E '^\s*\[[0-9]+/[0-9]+\] ' | sed -u -E 's/^\s*/  /; s/ -o .*//' &
wait "$pip_pid"
rc=$?
wait
set -e
if [ $rc -ne 0 ]; then
  echo "setup: building rpdhmm failed (exit $rc); the end of $LOG:" >&2
  tail -n 60 "$LOG" >&2
  exit $rc
fi

# The extras' dependencies, read from pyproject.toml.
"$VPY" - "${EXTRAS[@]}" > build/requirements.txt <<'PY'
import sys
try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11: the copy pip ships
    from pip._vendor import tomli as tomllib
with open("pyproject.toml", "rb") as f:
    project = tomllib.load(f)["project"]
lines = list(project["dependencies"])
for extra in sys.argv[1:]:
    lines += project["optional-dependencies"][extra]
print("\n".join(dict.fromkeys(lines)))
PY
echo "setup: installing the dependencies of the extras ${EXTRAS[*]}"
"${VPIP[@]}" install --progress-bar off -r build/requirements.txt
echo "setup: done ($("$VPY" -c 'import rpdhmm; print("rpdhmm", rpdhmm.__version__)'))"
