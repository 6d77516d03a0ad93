#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang (-fsanitize=fuzzer,address,undefined;
# every library instrumented for coverage) in build-fuzz and runs each for a bounded time over a
# copy of its seed corpus. Fails on the first crash, leak, sanitizer report, timeout or OOM.
#
#   tools/fuzz.sh                 # every target, 60 s each
#   tools/fuzz.sh 20              # 20 s each
#   tools/fuzz.sh 300 fuzz_lists  # one target, 5 minutes
#
# Needs clang and libclang-rt-dev: it runs tools/setup.sh --clang, which installs them.
# Findings are left in build-fuzz/findings/<target>/ (crash-*, leak-*, timeout-*, oom-*);
# reproduce one with
#   build-fuzz/tests/fuzz/<target> build-fuzz/findings/<target>/crash-...
# New inputs that raise coverage go to build-fuzz/corpus/<target>/; copy the small, interesting
# ones into tests/fuzz/corpus/<name>/ to keep them as seeds.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SECONDS_PER_TARGET="${1:-60}"
shift || true
BUILD="${VSCAN_FUZZ_BUILD:-$REPO/build-fuzz}"
JOBS="${JOBS:-2}"

"$REPO/tools/setup.sh" --clang
CXX_BIN="${CXX_FUZZ:-$(command -v clang++ || command -v clang++-14 || true)}"
if [ -z "$CXX_BIN" ]; then
  echo "fuzz: clang++ not found (tools/setup.sh --clang installs clang and libclang-rt-dev)" >&2
  exit 2
fi

cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER="$CXX_BIN" \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link" \
  -DVSCAN_FUZZ=ON -DVSCAN_SANITIZE=ON -DVSCAN_BUILD_TESTS=OFF -DVSCAN_BUILD_BENCHMARKS=OFF >/dev/null

all_targets=(fuzz_lists fuzz_trajectory fuzz_intrinsics fuzz_image fuzz_mesh_ply fuzz_mesh_obj
             fuzz_mesh_off)
targets=("$@")
((${#targets[@]})) || targets=("${all_targets[@]}")
cmake --build "$BUILD" -j"$JOBS" --target "${targets[@]}"

# Leaks are real findings here: only vscan_io and the target run, no thread pools.
export ASAN_OPTIONS="${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1:allocator_may_return_null=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}"
status=0
for t in "${targets[@]}"; do
  seeds="$REPO/tests/fuzz/corpus/${t#fuzz_}"
  corpus="$BUILD/corpus/$t"
  findings="$BUILD/findings/$t"
  mkdir -p "$corpus" "$findings"
  echo "fuzz: $t for ${SECONDS_PER_TARGET} s (seeds: ${seeds#$REPO/})"
  # The seeds are read-only inputs; new coverage goes to build-fuzz/corpus only.
  if ! "$BUILD/tests/fuzz/$t" "$corpus" "$seeds" -max_total_time="$SECONDS_PER_TARGET" \
      -max_len=8192 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$findings/" >"$BUILD/findings/$t.log" 2>&1; then
    echo "fuzz: $t FAILED; see $BUILD/findings/$t.log and $findings/" >&2
    tail -n 40 "$BUILD/findings/$t.log" >&2
    status=1
  else
    grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$BUILD/findings/$t.log" |
      tr '\n' ' ' | sed "s/^/fuzz: $t ok: /"
    echo
  fi
done
exit "$status"
