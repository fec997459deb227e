#!/usr/bin/env bash
# One GPU training call of anymal_reach within a wall-clock budget, then the project's evaluation.
#   bash benchmarks/gpu_train_reach.sh OUT_DIR BUDGET_S [RESUME_LOGS_ROOT]
# Leaves in OUT_DIR: the newest checkpoint, the TensorBoard events file, train.log, eval.json.
set -u
OUT=$1; BUDGET=$2; RESUME_ROOT=${3:-}
LOGS=/tmp/lb_logs
mkdir -p "$LOGS" "$OUT"
if [ -n "$RESUME_ROOT" ]; then cp -r "$RESUME_ROOT"/. "$LOGS"/; RES="--resume"; else RES=""; fi
START=$(date +%s)
PYTHONUNBUFFERED=1 timeout --signal=INT $((BUDGET + 60)) python legged_badminton/train.py --task anymal_reach --max_wall_s "$BUDGET" --headless \
  --seed 1 --max_iterations 100000 --logs_root "$LOGS" $RES > "$OUT/train.log" 2>&1
echo "train exit $? after $(( $(date +%s) - START )) s" | tee -a "$OUT/train.log"
RUN=$(ls -td "$LOGS"/anymal_reach/*/ | head -1)
CKPT=$(ls "$RUN"/model_*.pt | sed 's/.*model_\([0-9]*\)\.pt/\1 &/' | sort -n | tail -1 | cut -d' ' -f2)
cp "$CKPT" "$OUT/"; cp "$RUN"/events.out.tfevents.* "$OUT/"
PYTHONUNBUFFERED=1 python -m legged_badminton.evaluate --task anymal_reach --logs_root "$LOGS" --num_envs 4096 \
  --steps 1000 --seed 7 --out "$OUT/eval.json" > "$OUT/eval.log" 2>&1; tail -15 "$OUT/eval.log"
grep -E "Learning iteration|Task/success_rate|Task/reach_error|Steps per second" "$OUT/train.log" | tail -8
