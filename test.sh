#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite through ctest (GUI tests run
# under xvfb-run by themselves).
#   ./test.sh               Release build in build/, all tests
#   ./test.sh --sanitize    AddressSanitizer + UBSan build in build-asan/, all tests
#   ./test.sh --fuzz SECS   libFuzzer targets for SECS seconds each (clang build in build-fuzz/)
# Options for the release and sanitizer runs:
#   --filter REGEX          only the ctest tests whose names match REGEX (ctest -R)
#   --no-ui                 without the viewer and its GUI tests (-DPLENO_BUILD_UI=OFF)
set -euo pipefail
cd "$(dirname "$0")"

mode=release
fuzz_seconds=0
filter=()
ui=ON
while [[ $# -gt 0 ]]; do
  case "$1" in
    --sanitize) mode=sanitize; shift ;;
    --fuzz) mode=fuzz; fuzz_seconds=${2:?"--fuzz needs a number of seconds"}; shift 2 ;;
    --filter) filter=(-R "${2:?"--filter needs a ctest name regex"}"); shift 2 ;;
    --no-ui) ui=OFF; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done

jobs=$(nproc)
launcher=()
if command -v ccache >/dev/null 2>&1; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache); fi
case "$mode" in
  release)
    ./third_party/install_deps.sh
    cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DPLENO_BUILD_UI="$ui" >/dev/null
    cmake --build build -j"$jobs"
    cd build && ctest --output-on-failure -j"$jobs" --timeout 900 "${filter[@]}"
    ;;
  sanitize)
    ./third_party/install_deps.sh
    # Any ASan or UBSan report fails the test it happens in (abort / halt_on_error).
    cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPLENO_SANITIZE=ON -DPLENO_BUILD_BENCH=OFF \
      -DPLENO_BUILD_UI="$ui" "${launcher[@]}" >/dev/null
    cmake --build build-asan -j"$jobs"
    echo "[sanitize] built in ${SECONDS} s"
    cd build-asan && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
      ctest --output-on-failure -j"$jobs" --timeout 1800 "${filter[@]}"
    echo "[sanitize] built and ran in ${SECONDS} s"
    ;;
  fuzz)
    # One target at a time, each from a fresh copy of its seed corpus (tests/fuzz/corpus/<t>/)
    # in build-fuzz/fuzz-work/<t>/; crash, leak, timeout and OOM inputs land in .../crashes/.
    # cov is libFuzzer's count of covered edges, "of" the instrumented edges of the binary.
    # PLENO_FUZZ_TARGETS="image snapshot" picks a subset.
    [[ "$fuzz_seconds" =~ ^[0-9]+$ && "$fuzz_seconds" -gt 0 ]] || { echo "test.sh: --fuzz needs a positive number of seconds" >&2; exit 2; }
    PLENO_WITH_CLANG=1 ./third_party/install_deps.sh
    cmake -S . -B build-fuzz -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DPLENO_FUZZ=ON -DPLENO_BUILD_UI=OFF -DPLENO_BUILD_BENCH=OFF "${launcher[@]}" >/dev/null
    read -r -a targets <<< "${PLENO_FUZZ_TARGETS:-transforms colmap image exr snapshot}"
    cmake --build build-fuzz -j"$jobs" --target "${targets[@]/#/fuzz_}"
    root=$PWD
    failed=0
    summary=()
    for t in "${targets[@]}"; do
      work=$root/build-fuzz/fuzz-work/$t
      rm -rf "$work"
      mkdir -p "$work/corpus" "$work/crashes"
      cp "$root/tests/fuzz/corpus/$t/"* "$work/corpus/"
      dict=()
      if [[ -f "$root/tests/fuzz/$t.dict" ]]; then dict=("-dict=$root/tests/fuzz/$t.dict"); fi
      echo "[fuzz] $t: ${fuzz_seconds} s (log: $work/fuzz.log)"
      rc=0
      (cd "$work" && nice "$root/build-fuzz/tests/fuzz/fuzz_$t" -max_total_time="$fuzz_seconds" -rss_limit_mb=2048 \
        -timeout=30 -print_final_stats=1 -artifact_prefix="$work/crashes/" "${dict[@]}" corpus) >"$work/fuzz.log" 2>&1 || rc=$?
      execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/fuzz.log" | tail -1)
      # cov: edges covered, ft: features (edge + hit-count buckets), from libFuzzer's last status line.
      last=$(grep -E '^#[0-9]+' "$work/fuzz.log" | tail -1 || true)
      cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<< "$last")
      ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<< "$last")
      corp=$(sed -n 's/.* corp: \([0-9]*\)\/.*/\1/p' <<< "$last")
      pcs=$(sed -n 's/.*(\([0-9]*\) inline 8-bit counters).*/\1/p' "$work/fuzz.log" | head -1)
      # libFuzzer names its artifacts crash-, leak-, timeout-, oom- (failures) and slow-unit- (> 10 s, a warning).
      crashes=$(find "$work/crashes" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l)
      slow=$(find "$work/crashes" -type f -name 'slow-unit-*' | wc -l)
      line=$(printf '%-11s execs %-10s cov %-6s of %-7s ft %-7s corpus %-5s crashes %s slow %s' "$t" "${execs:-?}" \
        "${cov:-?}" "${pcs:-?}" "${ft:-?}" "${corp:-?}" "$crashes" "$slow")
      summary+=("$line")
      echo "[fuzz] $line"
      if [[ $rc -ne 0 || $crashes -gt 0 ]]; then
        failed=1
        echo "[fuzz] $t FAILED (exit $rc); reproducers in $work/crashes/, the end of the log:" >&2
        tail -40 "$work/fuzz.log" >&2
      fi
    done
    echo "[fuzz] summary (${fuzz_seconds} s per target):"
    printf '  %s\n' "${summary[@]}"
    exit $failed
    ;;
esac
