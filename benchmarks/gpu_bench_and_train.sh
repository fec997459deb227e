#!/usr/bin/env bash
# One GPU call when device time is short: the env benchmark of a task at 4096 envs (against the raw physics of the
# same model), then its training for what is left of TOTAL_S, then the evaluation (benchmarks/gpu_train.sh).
#   bash benchmarks/gpu_bench_and_train.sh TASK OUT_DIR TOTAL_S [RESUME_LOGS_ROOT] [EVAL_STEPS]
# Staging first (docs/gpu_runbook.md): the warp and wheel unpack calls, then this call carrying .gpu/k (kernels).
set -u
TASK=$1; OUT=$2; TOTAL=$3; RESUME_ROOT=${4:-}; EVAL_STEPS=${5:-1500}
START=$(date +%s)
mkdir -p "$OUT" ~/.gpu-stage/warp-cache/1.19.0
if [ -f .gpu/k/kernels_sm90.tar.xz ]; then tar -xJf .gpu/k/kernels_sm90.tar.xz -C ~/.gpu-stage/warp-cache/1.19.0; fi
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/card.txt"
timeout 170 python benchmarks/bench_env.py --task "$TASK" --num_envs 4096 --steps 200 \
  --json "$OUT/bench_env_$TASK.json" 2>&1 | grep -v "iterations limit reached\|To disable the print warning" \
  | tail -6 | tee "$OUT/bench_env.log"
# the evaluation's two passes (perceived and ground-truth command, 1500 steps) need about 130 s with a warm compile cache
TRAIN=$(( TOTAL - ($(date +%s) - START) - 140 ))
if [ "$TRAIN" -lt 60 ]; then echo "no time left to train ($TRAIN s)"; exit 0; fi
echo "training for $TRAIN s"
bash benchmarks/gpu_train.sh "$TASK" "$OUT/train" "$TRAIN" "$RESUME_ROOT" "$EVAL_STEPS"
echo "total $(( $(date +%s) - START )) s"
