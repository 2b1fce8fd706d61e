#!/usr/bin/env bash
# Run every test of rpdhmm: set up (scripts/setup.sh test), run the C++ tests
# with ctest in the build setup.sh made (the one pytest imports), again under
# AddressSanitizer and UndefinedBehaviorSanitizer (scripts/sanitize.sh, its own
# build directory), then the Python tests with pytest.
# Arguments are passed to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
stage() { echo "== $1 (at $((SECONDS - start)) s)"; }

stage "set-up (scripts/setup.sh test)"
bash scripts/setup.sh test
export PATH="$PWD/.venv/bin:$PATH"
JOBS="${JOBS:-$(nproc)}"

stage "lint (ruff)"
.venv/bin/python -m ruff check python tests bench tools

stage "C++ tests (ctest, in build/python: the build the Python package uses)"
ctest --test-dir build/python --output-on-failure -j "$JOBS"

stage "C++ tests under AddressSanitizer and UndefinedBehaviorSanitizer (ctest)"
bash scripts/sanitize.sh build/cpp-sanitize
# On a CI machine (CI set, as CI services do, and not to false or 0) the
# passed sanitizer build is removed: its ~0.5 GB are not needed again there,
# and disks there are small.
case "${CI:-}" in
  "" | 0 | false | FALSE | False) ;;
  *)
    du -sh build/cpp-sanitize | sed 's/^/removing the passed sanitizer build: /'
    rm -rf build/cpp-sanitize
    ;;
esac

stage "Python tests (pytest)"
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [ $rc -eq 5 ]; then
  echo "pytest collected no tests: that is a failure here"
  exit 1
fi
exit $rc
