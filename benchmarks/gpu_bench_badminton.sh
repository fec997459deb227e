#!/usr/bin/env bash
# The badminton tasks' speed rows in one GPU call within TOTAL_S (docs/performance.md): env vs raw physics at 4096
# envs (anymal_badminton, then g1_badminton), anymal_badminton's end-to-end training throughput with its split, and
# the badminton step's per-phase times with its top kernels (bench_env_stages.py).
#   bash benchmarks/gpu_bench_badminton.sh OUT_DIR TOTAL_S
# Staging first (docs/gpu_runbook.md); carry .gpu/k so the kernels need no compile here.
set -u
OUT=$1; TOTAL=${2:-400}
START=$(date +%s)
left() { echo $(( TOTAL - ($(date +%s) - START) - 5 )); }
quiet() { grep --line-buffered -v "iterations limit reached\|To disable the print warning"; }
mkdir -p "$OUT" ~/.gpu-stage/warp-cache/1.19.0
if [ -f .gpu/k/kernels_sm90.tar.xz ]; then tar -xJf .gpu/k/kernels_sm90.tar.xz -C ~/.gpu-stage/warp-cache/1.19.0; fi
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/card.txt"
T=$(left); [ "$T" -gt 170 ] && T=170
timeout "$T" python benchmarks/bench_env.py --task anymal_badminton --num_envs 4096 --steps 200 \
  --json "$OUT/bench_env_anymal_badminton.json" 2>&1 | quiet | tail -4
T=$(left); [ "$T" -gt 150 ] && T=150
[ "$T" -gt 40 ] && timeout "$T" python benchmarks/bench_train.py --task anymal_badminton --num_envs 4096 \
  --iterations 5 --warmup 2 --json "$OUT/bench_train_anymal_badminton.json" 2>&1 | quiet | tail -16
T=$(left)
[ "$T" -gt 40 ] && timeout "$T" python benchmarks/bench_env.py --task g1_badminton --num_envs 4096 --steps 200 \
  --json "$OUT/bench_env_g1_badminton.json" 2>&1 | quiet | tail -4
T=$(left)  # where the badminton step's time goes (docs/performance.md: 1.92x of its physics on 2026-12-22)
[ "$T" -gt 60 ] && timeout "$T" python benchmarks/bench_env_stages.py --task anymal_badminton --num_envs 4096 \
  --steps 100 --kernels 25 --terms --json "$OUT/bench_env_stages_anymal_badminton.json" 2>&1 | quiet | tail -40
echo "total $(( $(date +%s) - START )) s"
