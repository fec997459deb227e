#!/usr/bin/env bash
# One GPU call that decides EnvCfg.torch_compile_mode (issue 10's speed target): the CUDA-graph replay of the env's
# torch stages against eager stepping (the rest is skipped if it crashes), then the env rate against the raw physics in both modes, the stage profile and
# the end-to-end training rate with graphs. Each step has its own time limit, so one that hangs costs only itself.
#   bash benchmarks/gpu_cudagraph_check.sh OUT_DIR [TASK]
set -u
OUT=$1; TASK=${2:-anymal_badminton}
mkdir -p "$OUT"
step() {  # step NAME LIMIT_S COMMAND...: its log in OUT/NAME.log, the exit status and seconds in OUT/steps.txt
  local name=$1 limit=$2; shift 2
  local t0=$(date +%s)
  PYTHONUNBUFFERED=1 timeout --signal=INT "$limit" "$@" > "$OUT/$name.log" 2>&1
  local rc=$?
  echo "$name rc=$rc $(( $(date +%s) - t0 )) s" | tee -a "$OUT/steps.txt"
  grep -v "overflow\|nefc\|To disable the print warning" "$OUT/$name.log" | tail -12
}
step preflight 230 python benchmarks/preflight_compile.py --task "$TASK" --device cuda --num_envs 64 \
  --compile_mode reduce-overhead
# a replay that crashes leaves nothing to measure (rc 3 is a numerical difference: compare it with the noise floor)
grep -q "^preflight rc=[03] " "$OUT/steps.txt" || { echo "preflight failed: the rest is skipped"; exit 1; }
for m in reduce-overhead default; do
  step "bench_env_$m" 120 python benchmarks/bench_env.py --task "$TASK" --num_envs 4096 --steps 200 \
    --compile_mode "$m" --json "$OUT/bench_env_$m.json"
done
step bench_train 120 python benchmarks/bench_train.py --task "$TASK" --num_envs 4096 --iterations 5 --warmup 2 \
  --compile_mode reduce-overhead --json "$OUT/bench_train_reduce-overhead.json"
# last: the least needed row, the one a 10-minute call limit cuts
step stages_reduce-overhead 100 python benchmarks/bench_env_stages.py --task "$TASK" --num_envs 4096 --steps 100 \
  --kernels 0 --compile_mode reduce-overhead --json "$OUT/stages_reduce-overhead.json"
