#!/usr/bin/env bash
# Short CI run of every libFuzzer target in tests/fuzz (issue 14): builds them with Clang
# (libFuzzer + ASan + UBSan, -O1) in build/ci-fuzz and runs each for CADFIT_FUZZ_SECONDS
# (default 20) from a seed corpus of the repository's own small inputs (examples/tests/inputs,
# by format). A crash, sanitizer report, leak, slow input (over 10 s) or an input that needs
# more than 2 GB fails the run; the reproducer is left in build/ci-fuzz/findings/ (replay it
# with build/ci-fuzz/tests/fuzz/cadfit_fuzz_<name> <file>).
#
# Longer run (README, Testing): CADFIT_FUZZ_SECONDS=300 bash cmake/run_fuzz.sh
# One target: CADFIT_FUZZ_ONLY=ply bash cmake/run_fuzz.sh
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${CADFIT_FUZZ_SECONDS:-10}"
only="${CADFIT_FUZZ_ONLY:-}"
build=build/ci-fuzz
inputs=examples/tests/inputs
command -v clang++ >/dev/null || { echo "run_fuzz: clang++ not found (cmake/install_deps.sh installs it)" >&2; exit 1; }

start=$(date +%s)
cmake -S . -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" -DCADFIT_OPENMP=OFF -DCADFIT_BUILD_EXAMPLES=OFF \
  -DCADFIT_BUILD_BENCH=OFF -DCADFIT_HEADER_TESTS=OFF -DCADFIT_CONSUMER_TESTS=OFF >/dev/null

names=()
for src in tests/fuzz/fuzz_*.cpp; do
  name=$(basename "$src" .cpp)
  name=${name#fuzz_}
  [ -n "$only" ] && [ "$name" != "$only" ] && continue
  names+=("$name")
done
targets=()
for n in "${names[@]}"; do targets+=("cadfit_fuzz_$n"); done
cmake --build "$build" -j2 --target "${targets[@]}"
built=$(date +%s)

# The seed files of a target: its format's inputs (every input for the dispatcher).
seeds_of() {
  case "$1" in
    ply | pcd | off | obj | stl | vtk) find "$inputs" -name "*.$1" ;;
    xyz) find "$inputs" -name "*.xyz" -o -name "*.csv" -o -name "*.points" ;;
    png) find "$inputs" -name "*.png" ;;
    yolo) find "$inputs" -name "detections.txt" ;;
    *) find "$inputs" -type f ! -name "*.py" ;;
  esac
}

mkdir -p "$build/findings"
failed=()
for n in "${names[@]}"; do
  corpus="$build/corpus/$n"
  seeds="$build/seeds/$n"
  rm -rf "$seeds"
  mkdir -p "$corpus" "$seeds"
  while IFS= read -r f; do cp "$f" "$seeds/"; done < <(seeds_of "$n")
  exe="$build/tests/fuzz/cadfit_fuzz_$n"
  if [ ! -x "$exe" ]; then
    echo "run_fuzz: $exe was not built (fuzz_png needs libpng)" >&2
    failed+=("$n")
    continue
  fi
  log="$build/findings/$n.log"
  # The first corpus folder receives the new inputs; the seeds stay read-only.
  if "$exe" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -seed=1 \
    -print_final_stats=1 -artifact_prefix="$build/findings/$n-" "$corpus" "$seeds" >"$log" 2>&1; then
    echo "fuzz $n: $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$') inputs in ${seconds} s, clean"
  else
    echo "fuzz $n: FAILED (log $log):" >&2
    tail -30 "$log" >&2
    failed+=("$n")
  fi
done
end=$(date +%s)
echo "run_fuzz: ${#names[@]} targets, build $((built - start)) s, fuzzing $((end - built)) s"
if [ ${#failed[@]} -gt 0 ]; then
  echo "run_fuzz: failed: ${failed[*]}" >&2
  exit 1
fi
