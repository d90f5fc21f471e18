#!/usr/bin/env bash
# Installs the Debian/Ubuntu packages cadfit's build, tests, examples and benchmarks need (clang
# and libclang-rt-dev: the libFuzzer targets of cmake/run_fuzz.sh),
# only when one is missing. Runs as root (or through sudo when it is available).
set -euo pipefail
packages=(cmake g++ make clang-format git libeigen3-dev libnanoflann-dev catch2 libbenchmark-dev libpng-dev zlib1g-dev libcli11-dev nlohmann-json3-dev clang libclang-rt-dev libomp-dev python3)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "cadfit: installing ${missing[*]}" >&2
SUDO=""
[ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null && SUDO=sudo
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
