#!/usr/bin/env bash
# Builds the harness (Release) against a generated tree and runs the loop benchmark.
# usage: firmware_harness/bench/run_bench.sh [GENERATED_DIR] [BUILD_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
gen="${1:-$here/../generated_c}"
build="${2:-$here/../build/fw-bench}"
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release -DLFJC_GENERATED_DIR="$gen" >/dev/null
cmake --build "$build" --target lfjc_fw_bench >/dev/null
"$build/lfjc_fw_bench" --rate 10000 --seconds 10
