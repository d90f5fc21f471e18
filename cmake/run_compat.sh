#!/usr/bin/env bash
# Compatibility builds against every dependency version README.md promises beyond Debian 12's
# (which the main presets use), all from ../shared/vendor. Each build compiles only what it proves:
# - nanoflann 1.5.5 and 1.6.3: the search tests. search/kdtree.hpp is the only header that
#   includes nanoflann, and tests/search calls every query it wraps (against brute force);
# - nanoflann 1.12.1 (the newest): the search, ICP and consumer (find_package) tests;
# - Catch2 3.7.1: the search and ICP tests.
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
  -DCADFIT_HEADER_TESTS=OFF -DCADFIT_UNITY_TESTS=ON)

run_one() {  # name, expected-tests-regex, "target target...", extra cmake args...
  local name=$1 regex=$2 target targets=()
  for target in $3; do targets+=(--target "$target"); done
  shift 3
  echo "== compat: $name" >&2
  cmake -S "$root" -B "build/compat-$name" "${common[@]}" "$@" >/dev/null
  cmake --build "build/compat-$name" "${targets[@]}" -j "$jobs"
  # --no-tests=error: a regex that matches nothing (a renamed test) fails instead of passing.
  ctest --test-dir "build/compat-$name" -R "$regex" --output-on-failure --no-tests=error -j "$jobs"
}

for v in 1.5.5 1.6.3 1.12.1; do
  hex=$(sed -n 's/^#define NANOFLANN_VERSION \(0x[0-9A-Fa-f]*\).*/\1/p' \
    "$vendor/nanoflann-$v/include/nanoflann.hpp")
  if [ "$v" = 1.12.1 ]; then
    regex='^(search|icp|consumer_find_package)$' built='cadfit_test_search cadfit_test_icp'
  else
    regex='^search$' built='cadfit_test_search' cons=-DCADFIT_CONSUMER_TESTS=OFF
  fi
  run_one "nanoflann-$v" "$regex" "$built" ${cons:-} \
    "-DCADFIT_NANOFLANN_INCLUDE_DIR=$vendor/nanoflann-$v/include" \
    "-DCADFIT_EXPECT_NANOFLANN_VERSION=$hex"
  cons=
done

# Catch2 3.7.1, built and installed once into the build folder; as a unity build (57 s of CPU
# against 104 s file by file, measured).
prefix=$root/build/compat-catch2-3.7.1-prefix
if [ ! -f "$prefix/lib/cmake/Catch2/Catch2Config.cmake" ]; then
  cmake -S "$vendor/catch2-3.7.1" -B build/compat-catch2-3.7.1-src -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_UNITY_BUILD=ON -DBUILD_TESTING=OFF -DCATCH_INSTALL_DOCS=OFF -DCATCH_INSTALL_EXTRAS=ON \
    >/dev/null
  cmake --build build/compat-catch2-3.7.1-src -j "$jobs"
  cmake --install build/compat-catch2-3.7.1-src --prefix "$prefix" >/dev/null
fi
run_one "catch2-3.7.1" '^(search|icp)$' "cadfit_test_search cadfit_test_icp" "-DCMAKE_PREFIX_PATH=$prefix" \
  -DCADFIT_EXPECT_CATCH2_MAJOR=3 -DCADFIT_CONSUMER_TESTS=OFF
echo "run_compat: nanoflann 1.5.5, 1.6.3, 1.12.1 and Catch2 3.7.1 passed" >&2
