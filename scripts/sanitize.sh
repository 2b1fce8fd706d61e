#!/usr/bin/env bash
# Build the C++ library and its tests with AddressSanitizer and
# UndefinedBehaviorSanitizer in their own build directory and run ctest there.
# Any sanitizer report fails the run (-fno-sanitize-recover=all, halt_on_error).
#
#   bash scripts/sanitize.sh [build-dir]      (default build/cpp-sanitize)
#
# Debug at -O1: assertions stay on and the tests run in seconds. -g1: line
# tables and function names, all a sanitizer's stack trace prints, in a build
# of about 0.5 GB (full -g made 1.8 GB of Eigen's debug information). Left out:
# the Orocos KDL cross-check (it links Debian's uninstrumented KDL, urdfdom and
# TinyXML) and the packaging test (it links an uninstrumented consumer against
# the instrumented static library); both run in the normal ctest stage.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build/cpp-sanitize}"
JOBS="${JOBS:-$(nproc)}"
mkdir -p "$(dirname "$BUILD")"
PY=()
[ -x .venv/bin/python ] && PY=(-DPython_EXECUTABLE="$PWD/.venv/bin/python")
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-g1 -O1" \
  -DRPDHMM_SANITIZE=address,undefined -DRPDHMM_BUILD_TESTS=ON -DRPDHMM_BUILD_KDL_TEST=OFF \
  "${PY[@]}" > "$BUILD.configure.log" 2>&1 || { cat "$BUILD.configure.log"; exit 1; }
rm -f "$BUILD.configure.log"
cmake --build "$BUILD" -j "$JOBS"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1:detect_stack_use_after_return=1:strict_string_checks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
ctest --test-dir "$BUILD" --output-on-failure -j "$JOBS"
