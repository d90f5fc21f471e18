#!/usr/bin/env bash
# Builds and runs the whole test suite twice: a release build and an ASan+UBSan build, both with
# -Wall -Wextra -Wpedantic -Werror; then the compatibility builds (cmake/run_compat.sh: the
# search, ICP and consumer tests against nanoflann 1.5.5, 1.6.3, 1.12.1 and Catch2 3.7.1 from
# ../shared/vendor); then a short run of every fuzzer (cmake/run_fuzz.sh: Clang + libFuzzer, 10 s a
# parser). Installs missing Debian packages first; checks formatting before building.
set -euo pipefail
cd "$(dirname "$0")/.."
bash cmake/install_deps.sh
bash cmake/check_format.sh
bash cmake/check_layers.sh
for preset in ci ci-asan; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
  ctest --preset "$preset"
done
bash cmake/run_compat.sh
bash cmake/run_fuzz.sh
