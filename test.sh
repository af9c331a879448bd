#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite through ctest (GUI tests run
# under xvfb-run by themselves).
#   ./test.sh               Release build in build/, all tests
#   ./test.sh --sanitize    AddressSanitizer + UBSan build in build-asan/, all tests
#   ./test.sh --fuzz SECS   libFuzzer targets for SECS seconds each (clang build in build-fuzz/)
set -euo pipefail
cd "$(dirname "$0")"

mode=release
fuzz_seconds=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --sanitize) mode=sanitize; shift ;;
    --fuzz) mode=fuzz; fuzz_seconds=${2:?"--fuzz needs a number of seconds"}; shift 2 ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done

jobs=$(nproc)
case "$mode" in
  release)
    ./third_party/install_deps.sh
    cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
    cmake --build build -j"$jobs"
    cd build && ctest --output-on-failure -j"$jobs" --timeout 900
    ;;
  sanitize)
    ./third_party/install_deps.sh
    cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPLENO_SANITIZE=ON -DPLENO_BUILD_BENCH=OFF >/dev/null
    cmake --build build-asan -j"$jobs"
    cd build-asan && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
      ctest --output-on-failure -j"$jobs" --timeout 1800
    ;;
  fuzz)
    echo "test.sh --fuzz: the fuzz targets are not built yet (issue 8)" >&2
    exit 1
    ;;
esac
