#!/usr/bin/env bash
# Compatibility builds: the search, ICP and consumer tests against every dependency version
# README.md promises beyond Debian 12's (which the main presets use): nanoflann 1.5.5, 1.6.3 and
# 1.12.1, and Catch2 3.7.1, all from ../shared/vendor. Each build compiles only what it proves.
# Usage: bash cmake/run_compat.sh   (after cmake/install_deps.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
vendor=${CADFIT_VENDOR_DIR:-$root/../shared/vendor}
if [ ! -d "$vendor" ]; then
  echo "run_compat: $vendor is absent (set CADFIT_VENDOR_DIR); compatibility builds not run" >&2
  [ "${CI:-}" = "true" ] && exit 1
  exit 0
fi
jobs=${CADFIT_JOBS:-2}
common=(-DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O1 -DNDEBUG"
  -DCADFIT_WARNINGS_AS_ERRORS=ON -DCADFIT_BUILD_EXAMPLES=OFF -DCADFIT_BUILD_BENCH=OFF
  -DCADFIT_HEADER_TESTS=OFF)
targets=(--target cadfit_test_search --target cadfit_test_icp)

run_one() {  # name, expected-tests-regex, extra cmake args...
  local name=$1 regex=$2
  shift 2
  echo "== compat: $name" >&2
  cmake -S "$root" -B "build/compat-$name" "${common[@]}" "$@" >/dev/null
  cmake --build "build/compat-$name" "${targets[@]}" -j "$jobs"
  ctest --test-dir "build/compat-$name" -R "$regex" --output-on-failure -j "$jobs"
}

for v in 1.5.5 1.6.3 1.12.1; do
  hex=$(sed -n 's/^#define NANOFLANN_VERSION \(0x[0-9A-Fa-f]*\).*/\1/p' \
    "$vendor/nanoflann-$v/include/nanoflann.hpp")
  run_one "nanoflann-$v" '^(search|icp|consumer_find_package)$' \
    "-DCADFIT_NANOFLANN_INCLUDE_DIR=$vendor/nanoflann-$v/include" \
    "-DCADFIT_EXPECT_NANOFLANN_VERSION=$hex"
done

# Catch2 3.7.1, built and installed once into the build folder (about 3 minutes on 2 cores).
prefix=$root/build/compat-catch2-3.7.1-prefix
if [ ! -f "$prefix/lib/cmake/Catch2/Catch2Config.cmake" ]; then
  cmake -S "$vendor/catch2-3.7.1" -B build/compat-catch2-3.7.1-src -DCMAKE_BUILD_TYPE=Release \
    -DBUILD_TESTING=OFF -DCATCH_INSTALL_DOCS=OFF -DCATCH_INSTALL_EXTRAS=ON >/dev/null
  cmake --build build/compat-catch2-3.7.1-src -j "$jobs"
  cmake --install build/compat-catch2-3.7.1-src --prefix "$prefix" >/dev/null
fi
run_one "catch2-3.7.1" '^(search|icp)$' "-DCMAKE_PREFIX_PATH=$prefix" \
  -DCADFIT_EXPECT_CATCH2_MAJOR=3 -DCADFIT_CONSUMER_TESTS=OFF
echo "run_compat: nanoflann 1.5.5, 1.6.3, 1.12.1 and Catch2 3.7.1 passed" >&2
