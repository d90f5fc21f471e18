#!/usr/bin/env bash
# Builds and runs the whole test suite twice: a release build and an ASan+UBSan build, both with
# -Wall -Wextra -Wpedantic -Werror. Installs missing Debian packages first.
set -euo pipefail
cd "$(dirname "$0")/.."
bash cmake/install_deps.sh
bash cmake/check_format.sh
for preset in ci ci-asan; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
  ctest --preset "$preset"
done
