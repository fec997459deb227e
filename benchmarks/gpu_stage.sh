#!/usr/bin/env bash
# Ship the GPU staging (.gpu/a, .gpu/b from `gpu-wheels pack`, plus the precompiled kernels .gpu/k) in as many calls
# as the tree leaves room for. Every call ships the tracked tree besides what it carries, at most 64 MiB in all, and
# the tree grows with each committed policy, so the pieces are cut to fit the tree as it is now.
#
# Here:               bash benchmarks/gpu_stage.sh split        # writes .gpu/s/NN/, prints the calls to make
# On the machine, one call per piece in order, each carrying .gpu/s/NN, within the 30 s idle release:
#                     bash benchmarks/gpu_stage.sh receive .gpu/s/NN
# The call with the last piece also installs: the stack into ~/.gpu-site (gpu-wheels' own unpack) and the kernels
# into the Warp cache. Later calls start with `source ~/.gpu-site/env.sh`.
set -euo pipefail
LIMIT_MIB=${GPU_SHIP_LIMIT_MIB:-64}
MARGIN_MIB=${GPU_SHIP_MARGIN_MIB:-2}
STAGE=${GPU_STAGE:-$HOME/.gpu-stage}

tree_bytes() {  # what every call ships: tracked files and untracked files git does not ignore
  { git ls-files -z; git ls-files -z -o --exclude-standard; } | xargs -0 stat -c %s 2>/dev/null \
    | awk '{s += $1} END {print s + 0}'
}

split_pieces() {
  for d in .gpu/a .gpu/b; do
    [ -d "$d" ] || { echo "gpu_stage: $d missing: run 'bash ../shared/tools/gpu-wheels pack' first" >&2; exit 2; }
  done
  local tree room n
  tree=$(tree_bytes)
  room=$(( LIMIT_MIB * 1048576 - tree - MARGIN_MIB * 1048576 ))
  [ "$room" -ge 1048576 ] || { echo "gpu_stage: the tree is $((tree / 1048576)) MiB: no room left under ${LIMIT_MIB} MiB" >&2; exit 2; }
  rm -rf .gpu/s && mkdir -p .gpu/s
  # the bundle keeps gpu-wheels' layout (.gpu/a, .gpu/b, .gpu/k), so its own unpack runs on it unchanged
  tar -cf .gpu/s/bundle.tar --exclude=.gpu/s .gpu/a .gpu/b $( [ -d .gpu/k ] && echo .gpu/k )
  (cd .gpu/s && split -b "$room" -d -a 2 bundle.tar part. && rm bundle.tar)
  n=0
  for p in .gpu/s/part.*; do
    mkdir -p ".gpu/s/$(printf %02d $n)"; mv "$p" ".gpu/s/$(printf %02d $n)/"; n=$((n + 1))
  done
  echo "$n" > .gpu/s/count
  for i in $(seq 0 $((n - 1))); do cp .gpu/s/count ".gpu/s/$(printf %02d "$i")/"; done
  rm .gpu/s/count
  echo "tree $((tree / 1048576)) MiB, pieces of at most $((room / 1048576)) MiB: $n calls, in order:"
  for i in $(seq 0 $((n - 1))); do
    printf '  carry [".gpu/s/%02d"]: bash benchmarks/gpu_stage.sh receive .gpu/s/%02d\n' "$i" "$i"
  done
}

receive() {
  local dir=$1 count have
  [ -d "$dir" ] || { echo "gpu_stage: $dir was not carried" >&2; exit 2; }
  mkdir -p "$STAGE/pieces"
  cp "$dir"/part.* "$STAGE/pieces/"
  count=$(cat "$dir/count")
  have=$(ls "$STAGE/pieces" | wc -l)
  echo "piece $(basename "$dir"): $have of $count on this machine"
  [ "$have" -eq "$count" ] || exit 0
  rm -rf "$STAGE/bundle" && mkdir -p "$STAGE/bundle"
  cat "$STAGE"/pieces/part.* | tar -x -C "$STAGE/bundle"
  (cd "$STAGE/bundle" && bash .gpu/a/unpack.sh && bash .gpu/b/unpack.sh)
  if [ -f "$STAGE/bundle/.gpu/k/kernels_sm90.tar.xz" ]; then
    mkdir -p "$STAGE/warp-cache/1.19.0"
    tar -xJf "$STAGE/bundle/.gpu/k/kernels_sm90.tar.xz" -C "$STAGE/warp-cache/1.19.0"
    echo "kernels: $(ls "$STAGE/warp-cache/1.19.0" | wc -l) cache entries"
  fi
  rm -rf "$STAGE/bundle" "$STAGE/pieces"  # only now: a failed install can be retried without shipping again
}

case "${1:-}" in
  split) split_pieces ;;
  receive) receive "${2:?usage: gpu_stage.sh receive .gpu/s/NN}" ;;
  *) echo "usage: gpu_stage.sh split | receive .gpu/s/NN" >&2; exit 2 ;;
esac
