#!/usr/bin/env bash
# Short CI run of every libFuzzer target in tests/fuzz (issue 14): builds them with Clang
# (libFuzzer + ASan + UBSan, -O1) in build/ci-fuzz and runs each for CADFIT_FUZZ_SECONDS
# (default 10; two targets at a time) from a seed corpus of the repository's own small inputs
# (examples/tests/inputs, by format). A crash, sanitizer report, leak, slow input (over 10 s)
# or an input that needs more than 2 GB fails the run; the reproducer is left in build/ci-fuzz/findings/ (replay it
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
# One target's run; its verdict goes to findings/<name>.verdict ("clean ..." or "FAILED").
fuzz_one() {
  local n=$1 corpus="$build/corpus/$1" seeds="$build/seeds/$1" exe="$build/tests/fuzz/cadfit_fuzz_$1"
  local log="$build/findings/$1.log" verdict="$build/findings/$1.verdict"
  rm -rf "$seeds" "$log"
  mkdir -p "$corpus" "$seeds"
  while IFS= read -r f; do cp "$f" "$seeds/"; done < <(seeds_of "$n")
  if [ ! -x "$exe" ]; then
    echo "FAILED: $exe was not built (fuzz_png needs libpng)" >"$verdict"
    return
  fi
  # The first corpus folder receives the new inputs; the seeds stay read-only.
  if "$exe" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -seed=1 \
    -print_final_stats=1 -artifact_prefix="$build/findings/$n-" "$corpus" "$seeds" >"$log" 2>&1; then
    echo "clean: $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$') inputs in ${seconds} s" >"$verdict"
  else
    echo "FAILED (log $log)" >"$verdict"
  fi
}
# Two targets at a time (libFuzzer runs one thread; CI has 2 cores), each for its full time.
for n in "${names[@]}"; do
  rm -f "$build/findings/$n.verdict"
  while [ "$(jobs -rp | wc -l)" -ge 2 ]; do wait -n || true; done
  fuzz_one "$n" &
done
wait
failed=()
for n in "${names[@]}"; do
  verdict=$(cat "$build/findings/$n.verdict" 2>/dev/null || echo "FAILED (no verdict)")
  if [[ $verdict == clean* ]]; then
    echo "fuzz $n: ${verdict#clean: }, clean"
  else
    echo "fuzz $n: $verdict" >&2
    [ -f "$build/findings/$n.log" ] && tail -30 "$build/findings/$n.log" >&2
    failed+=("$n")
  fi
done
end=$(date +%s)
echo "run_fuzz: ${#names[@]} targets, build $((built - start)) s, fuzzing $((end - built)) s"
if [ ${#failed[@]} -gt 0 ]; then
  echo "run_fuzz: failed: ${failed[*]}" >&2
  exit 1
fi
