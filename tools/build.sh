#!/usr/bin/env bash
# Installs what is missing (tools/setup.sh), then configures and builds into build/ (Release).
#   tools/build.sh           # everything: libraries, vscan, tests, benchmarks
#   tools/build.sh vscan     # only the named targets (and what they need)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$repo/tools/setup.sh"
jobs="$(nproc 2>/dev/null || echo 2)"
cmake -S "$repo" -B "$repo/build" -DCMAKE_BUILD_TYPE=Release >/dev/null
if [ "$#" -gt 0 ]; then
  cmake --build "$repo/build" -j"$jobs" --target "$@"
else
  cmake --build "$repo/build" -j"$jobs"
fi
