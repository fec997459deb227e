#!/usr/bin/env bash
# One GPU training call of a task within a wall-clock budget, then the project's evaluation.
#   [COMPILE_MODE=reduce-overhead] [TRAIN_ARGS="..."] bash benchmarks/gpu_train.sh TASK OUT_DIR BUDGET_S [RESUME_LOGS_ROOT] [EVAL_STEPS]
# TRAIN_ARGS: more train.py flags, e.g. TRAIN_ARGS="--resume_from_task anymal_badminton" with RESUME_LOGS_ROOT
# `committed` starts a variant from the main task's committed policy.
# Leaves in OUT_DIR: the newest checkpoint, the TensorBoard events file, train.log (MuJoCo-Warp's per-step overflow
# warnings filtered), eval.json. EVAL_STEPS=0 skips the evaluations (about 110 s of a call on an H100: a call that
# another training call follows on the same machine). With RESUME_LOGS_ROOT (a logs root holding <task>/<run>/model_N.pt, or the word
# `committed` for resources/policies/<task>/) it resumes. EVAL_STEPS defaults to 1500 (15 s: whole episodes, so
# falls per episode mean something). An evaluation of 4096 envs costs its env build and compile (30-50 s on an H100)
# plus about 7 ms per step (fifth session of 2026-12-22, CUDA graphs).
set -u
TASK=$1; OUT=$2; BUDGET=$3; RESUME_ROOT=${4:-}; EVAL_STEPS=${5:-1500}
LOGS=/tmp/lb_logs
mkdir -p "$LOGS" "$OUT"
# RESUME_ROOT=committed: resume from the policy committed under resources/policies/<task>/ (train.py's fallback
# when the logs root has no run of the task), so nothing needs carrying
if [ "$RESUME_ROOT" = committed ]; then RES="--resume"
elif [ -n "$RESUME_ROOT" ]; then cp -r "$RESUME_ROOT"/. "$LOGS"/; RES="--resume"; else RES=""; fi
# a process of an earlier call still on the GPU (cut off by the command limit) slows this one: say so in the log
OTHERS=$(nvidia-smi --query-compute-apps=pid,process_name,used_memory --format=csv,noheader 2>/dev/null)
[ -n "$OTHERS" ] && echo "gpu_train: other processes on the GPU at the start: $OTHERS" | tee "$OUT/gpu_others.txt"
START=$(date +%s)
# train.py stops itself at the budget and saves that iteration (--max_wall_s); the timeout's SIGINT, 60 s later, is
# only a backstop: twice on 2026-12-22 a SIGINT from timeout ended train.py with no save (docs/gpu_runbook.md)
PYTHONUNBUFFERED=1 timeout --signal=INT $((BUDGET + 60)) python legged_badminton/train.py --task "$TASK" \
  --seed 1 --max_iterations 100000 --max_wall_s "$BUDGET" --logs_root "$LOGS" $RES \
  ${COMPILE_MODE:+--compile_mode "$COMPILE_MODE"} ${TRAIN_ARGS:-} 2>&1 \
  | grep --line-buffered -v "iterations limit reached\|To disable the print warning" > "$OUT/train.log"
echo "train exit ${PIPESTATUS[0]} after $(( $(date +%s) - START )) s" | tee -a "$OUT/train.log"
RUN=$(ls -td "$LOGS"/"$TASK"/*/ | head -1)
CKPT=$(ls "$RUN"/model_*.pt | sed 's/.*model_\([0-9]*\)\.pt/\1 &/' | sort -n | tail -1 | cut -d' ' -f2)
cp "$CKPT" "$OUT/"; cp "$RUN"/events.out.tfevents.* "$OUT/"
if [ "$EVAL_STEPS" = 0 ]; then echo "gpu_train: evaluations skipped (EVAL_STEPS=0)"
elif [ "$TASK" = anymal_locomotion ]; then  # velocity tracking, command by command (no swings to evaluate)
  PYTHONUNBUFFERED=1 python benchmarks/eval_locomotion.py --task "$TASK" --logs_root "$LOGS" --num_envs 1024 \
    --json "$OUT/eval.json" 2>&1 | grep -v "iterations limit reached\|To disable the print warning" | tail -12
else
PYTHONUNBUFFERED=1 python -m legged_badminton.evaluate --task "$TASK" --logs_root "$LOGS" --num_envs 4096 \
  --steps "$EVAL_STEPS" --seed 7 ${COMPILE_MODE:+--compile_mode "$COMPILE_MODE"} --out "$OUT/eval.json" 2> "$OUT/eval.log" | tail -30
fi
# tasks with shuttles: Level I with the ground-truth command too
if [ "$EVAL_STEPS" != 0 ] && [ "$TASK" != anymal_reach ] && [ "$TASK" != anymal_locomotion ]; then
  PYTHONUNBUFFERED=1 python -m legged_badminton.evaluate --task "$TASK" --logs_root "$LOGS" --num_envs 4096 \
    --steps "$EVAL_STEPS" --seed 7 ${COMPILE_MODE:+--compile_mode "$COMPILE_MODE"} --ground_truth_command --out "$OUT/eval_level1.json" 2>> "$OUT/eval.log" | tail -30
fi
grep -E "Learning iteration|Swing/success_rate|Swing/position_error|Velocity/lin_vel_error|Steps per second|Iteration time" "$OUT/train.log" | tail -10
