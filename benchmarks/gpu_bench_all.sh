#!/usr/bin/env bash
# The GPU benchmarks of docs/performance.md in one call, each bounded so that a failure cannot eat the call.
#   bash benchmarks/gpu_bench_all.sh OUT_DIR
# Leaves in OUT_DIR: bench.log (card, date, every benchmark's output) and bench_env.json.
set -u
OUT=$1; mkdir -p "$OUT"; LOG="$OUT/bench.log"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader; date -u; python -c "import torch, warp; print('torch', torch.__version__, 'warp', warp.__version__)"; } > "$LOG" 2>&1
run() { local t=$1; shift; echo "=== $* (limit ${t}s)" >> "$LOG"; local s=$(date +%s)
        timeout "$t" "$@" >> "$LOG" 2>&1; echo "=== rc $? after $(( $(date +%s) - s )) s" >> "$LOG"; }
run 240 python benchmarks/bench_env.py --task anymal_reach --num_envs 1024 4096 8192 --steps 200 --json "$OUT/bench_env.json"
run 60 python benchmarks/bench_perception_ekf.py --steps 1000
run 120 python benchmarks/bench_perception_ekf.py --steps 1000 --compile
run 120 python benchmarks/bench_sysid.py --duration 60
cat "$LOG"
