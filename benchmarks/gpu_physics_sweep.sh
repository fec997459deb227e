#!/usr/bin/env bash
# Physics settings sweep + per-kernel profile + env benchmark in one GPU call, each bounded by `timeout`.
#   bash benchmarks/gpu_physics_sweep.sh OUT_DIR [VARIANT ...]
# Leaves in OUT_DIR: sweep.log (card, date, all output), physics_options.json, bench_env.json.
set -u
OUT=$1; shift; mkdir -p "$OUT"; LOG="$OUT/sweep.log"
VARIANTS=${*:-base feet it6 it4 ls4 tol feet_it6}
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader; date -u; python -c "import torch, warp; print('torch', torch.__version__, 'warp', warp.__version__)"; } > "$LOG" 2>&1
run() { local t=$1; shift; echo "=== $* (limit ${t}s)" >> "$LOG"; local s=$(date +%s)
        timeout "$t" "$@" 2>&1 | grep -v "^Module \|^Warp UserWarning\|iterations limit reached\|To disable the print warning" >> "$LOG"; echo "=== rc ${PIPESTATUS[0]} after $(( $(date +%s) - s )) s" >> "$LOG"; }
run 300 python benchmarks/bench_physics_options.py --profile --num_envs 4096 --steps 100 --variants $VARIANTS --json "$OUT/physics_options.json"
run 200 python benchmarks/bench_env.py --task anymal_reach --num_envs 1024 4096 8192 --steps 200 --json "$OUT/bench_env.json"
cat "$LOG"
