#!/usr/bin/env bash
# cadfit beside PCL and Open3D on the same problems (bench/peers/bench_peers.cpp): configures
# build/bench-peers with CADFIT_BENCH_PEERS=ON, builds bench_peers, runs it 3 times
# (OMP_WAIT_POLICY=passive, medians) and prints the ratios cadfit / peer of wall and CPU time.
# Needs Debian's libpcl-dev and/or libopen3d-dev (`apt-get install --no-install-recommends
# libpcl-dev libopen3d-dev`); with one of them the other's rows are absent. Not run by CI.
# Usage: bash cmake/bench_peers.sh [extra Google Benchmark flags, e.g. --benchmark_filter=P2P]
# Environment: CADFIT_JOBS (build jobs, default 2), CADFIT_PEERS_DIR (build dir).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${CADFIT_PEERS_DIR:-build/bench-peers}
jobs=${CADFIT_JOBS:-2}
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DCADFIT_BENCH_PEERS=ON \
  -DCADFIT_BUILD_TESTS=OFF -DCADFIT_BUILD_EXAMPLES=OFF >/dev/null
cmake --build "$build" --target bench_peers -j "$jobs"
out="$build/bench_peers.json"
echo "bench_peers: $(date -u +%FT%TZ), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
OMP_WAIT_POLICY=passive "$build/bench/peers/bench_peers" --benchmark_repetitions=3 \
  --benchmark_report_aggregates_only=true --benchmark_out="$out" --benchmark_out_format=json "$@"
python3 - "$out" <<'EOF'
import json, re, sys
rows = {}
for b in json.load(open(sys.argv[1]))["benchmarks"]:
    if b.get("aggregate_name") != "median":
        continue
    m = re.match(r"BM_(\w+?)_(cadfit|open3d|pcl)(/.*?)?(/process_time)?(/real_time)?_median$", b["name"])
    if not m:
        continue
    case, lib, args = m.group(1), m.group(2), m.group(3) or ""
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b.get("time_unit", "ns")]
    rows.setdefault((case, args), {})[lib] = (b["real_time"] * scale, b["cpu_time"] * scale)
print("\nmedian of 3; ratio = cadfit / peer (below 1: cadfit faster)")
print(f"{'case':<34}{'cadfit wall/CPU ms':>20}{'peer':>8}{'peer wall/CPU ms':>20}{'wall':>7}{'CPU':>7}")
for (case, args), libs in sorted(rows.items()):
    if "cadfit" not in libs:
        continue
    cw, cc = libs["cadfit"]
    for peer in ("open3d", "pcl"):
        if peer in libs:
            pw, pc = libs[peer]
            print(f"{case + args:<34}{cw:>10.1f}/{cc:<9.1f}{peer:>8}{pw:>10.1f}/{pc:<9.1f}"
                  f"{cw / pw:>7.2f}{cc / pc:>7.2f}")
EOF
