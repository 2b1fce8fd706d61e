#!/usr/bin/env bash
# Run every test of rpdhmm: set up (scripts/setup.sh), build and run the C++
# tests with ctest, again under AddressSanitizer and UndefinedBehaviorSanitizer
# (scripts/sanitize.sh, its own build directory), then the Python tests with
# pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
JOBS="${JOBS:-$(nproc)}"

echo "== lint (ruff)"
.venv/bin/python -m ruff check python tests bench tools

echo "== C++ tests (ctest)"
cmake -S . -B build/cpp -G Ninja -DCMAKE_BUILD_TYPE=Release -DRPDHMM_BUILD_TESTS=ON \
  -DPython_EXECUTABLE="$PWD/.venv/bin/python" > build-cpp-configure.log 2>&1 \
  || { cat build-cpp-configure.log; exit 1; }
rm -f build-cpp-configure.log
cmake --build build/cpp -j "$JOBS"
ctest --test-dir build/cpp --output-on-failure -j "$JOBS"

echo "== C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer (ctest)"
bash scripts/sanitize.sh build/cpp-sanitize

echo "== Python tests (pytest)"
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [ $rc -eq 5 ]; then
  echo "pytest collected no tests: that is a failure here"
  exit 1
fi
exit $rc
