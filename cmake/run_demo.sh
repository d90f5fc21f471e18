#!/usr/bin/env bash
# Builds the examples in release mode and runs the demo, writing demo-out/report.json and demo-out/demo.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash cmake/install_deps.sh
cmake --preset release -DCADFIT_BUILD_TESTS=OFF -DCADFIT_BUILD_BENCH=OFF >/dev/null
cmake --build --preset release --target cadfit-demo
./build/release/examples/demo/cadfit-demo --out demo-out "$@"
