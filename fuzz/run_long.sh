#!/usr/bin/env bash
# The long fuzzing run: each target for RUNS executions or MINUTES, whichever comes
# first, from its saved corpus. The inputs that add coverage are merged into
# BUILD_DIR/fuzz-corpus/TARGET (the saved corpus stays as committed: copy a few back by
# hand when they are worth keeping). Findings are left as crash-*/timeout-*/oom-*/leak-*
# in OUT_DIR (default BUILD_DIR/fuzz-findings), and each target's log beside them.
# usage: fuzz/run_long.sh BUILD_DIR [RUNS] [MINUTES] [TARGET ...]
#   (BUILD_DIR configured with -DHEXREFINE_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++-14)
set -euo pipefail
build=$(cd "$1" && pwd) runs=${2:-1000000} minutes=${3:-20}
shift $(( $# < 3 ? $# : 3 ))
here=$(cd "$(dirname "$0")" && pwd)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for d in "$here"/corpus/*/; do targets+=("$(basename "$d")"); done
fi
out=${OUT_DIR:-$build/fuzz-findings}
mkdir -p "$out"
out=$(cd "$out" && pwd)
for t in "${targets[@]}"; do
  exe=$build/fuzz/$t
  [ -x "$exe" ] || { echo "no fuzzer $exe (build it first)"; exit 2; }
  new=$(mktemp -d)
  kept=$build/fuzz-corpus/$t
  mkdir -p "$kept"
  echo "== $t: up to $runs runs or $minutes min"
  (cd "$out" && "$exe" -runs="$runs" -max_total_time=$((minutes * 60)) -timeout=20 \
       -rss_limit_mb=2560 -malloc_limit_mb=2560 -print_final_stats=1 \
       "$new" "$kept" "$here/corpus/$t" 2>&1 | tee "$out/$t.log" | grep -E "^(#[0-9]+ +DONE|==[0-9]+==|stat::|SUMMARY)" || true)
  # Keep only what adds coverage to the saved corpus.
  "$exe" -merge=1 "$kept" "$new" >/dev/null 2>&1 || true
  rm -rf "$new"
done
ls "$out" | grep -E "^(crash|timeout|oom|leak|slow-unit)-" && echo "findings above, in $out" || echo "no findings"
