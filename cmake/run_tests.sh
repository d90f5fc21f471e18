#!/usr/bin/env bash
# Builds and runs the whole test suite twice: a release build and an ASan+UBSan build, both with
# -Wall -Wextra -Wpedantic -Werror; then the compatibility builds (cmake/run_compat.sh: the
# search, ICP and consumer tests against nanoflann 1.5.5, 1.6.3, 1.12.1 and Catch2 3.7.1 from
# ../shared/vendor); then a short run of every fuzzer (cmake/run_fuzz.sh: Clang + libFuzzer, 10 s a
# parser). Installs missing Debian packages first; checks formatting before building.
set -euo pipefail
cd "$(dirname "$0")/.."
# Each step's wall and CPU seconds go to stderr ("ci step ...") and to build/ci-steps.txt, so a slow
# run says where its time went.
started=$(date +%s)
step() {  # name, command...
  local name=$1 t0 c0 c1
  shift
  t0=$(date +%s)
  c0=$(awk '{print $14 + $15 + $16 + $17}' /proc/$$/stat)
  "$@"
  c1=$(awk '{print $14 + $15 + $16 + $17}' /proc/$$/stat)
  mkdir -p build
  printf 'ci step %-14s %5d s wall %6d s CPU (%d s since start)\n' "$name" $(($(date +%s) - t0)) \
    $(((c1 - c0) / $(getconf CLK_TCK))) $(($(date +%s) - started)) | tee -a build/ci-steps.txt >&2
}
rm -f build/ci-steps.txt
step deps bash cmake/install_deps.sh
step format bash cmake/check_format.sh
step layers bash cmake/check_layers.sh
step docs python3 tests/support/doc_coverage.py --require-all include/cadfit
for preset in ci ci-asan; do
  step "configure-$preset" cmake --preset "$preset" >/dev/null
  step "build-$preset" cmake --build --preset "$preset"
  step "test-$preset" ctest --preset "$preset"
done
step compat bash cmake/run_compat.sh
step fuzz bash cmake/run_fuzz.sh
