#!/usr/bin/env bash
# Installs the Debian 12 packages vscan needs, only those that are missing.
# This script is the single source of what the project installs.
# Options: --clang also installs clang and its runtime (libFuzzer, sanitizers) for
# tools/sanitize.sh and tools/fuzz.sh; normal builds use gcc and do not need them.
set -euo pipefail
packages=(
  build-essential cmake pkg-config
  libeigen3-dev libopenvdb-dev libboost-iostreams-dev libopencv-dev libembree-dev
  libopenmesh-dev libtinygltf-dev libtbb-dev
  libcli11-dev nlohmann-json3-dev libnanoflann-dev libgtest-dev libbenchmark-dev
  libmaxflow-dev  # Boykov-Kolmogorov max-flow (GPL-3): the graph cuts of vscan articulate
)
for arg in "$@"; do
  case "$arg" in
    --clang) packages+=(clang libclang-rt-14-dev) ;;  # Debian 12's clang is 14
    *) echo "setup: unknown option '$arg' (known: --clang)" >&2; exit 2 ;;
  esac
done
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all packages present"
fi

# Optional: the Khronos glTF-Validator (npm), used by tests/test_io_gltf_validator to check the
# .glb writer; that test skips when it is missing. Not fatal: the build does not need it.
# Pinned: every 2.x release is a prerelease (2.0.0-dev.*), which "@2" does not match.
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if command -v npm >/dev/null 2>&1 && [ ! -d "$REPO/.tools/node_modules/gltf-validator" ]; then
  echo "setup: installing gltf-validator into $REPO/.tools"
  if ! npm install --prefix "$REPO/.tools" gltf-validator@2.0.0-dev.3.10 --no-audit --no-fund; then
    echo "setup: warning: could not install gltf-validator (glTF validation test will skip)" >&2
  fi
fi
