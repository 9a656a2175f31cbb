#!/usr/bin/env bash
# The long fuzzing run: each target for RUNS executions or MINUTES, whichever comes
# first, keeping the new inputs that add coverage in the saved corpus (merged, so it
# stays small). Findings are left as crash-*/timeout-*/oom-*/leak-* in OUT_DIR.
# usage: fuzz/run_long.sh BUILD_DIR [RUNS] [MINUTES] [TARGET ...]
#   (BUILD_DIR configured with -DHEXREFINE_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++-14)
set -euo pipefail
build=$1 runs=${2:-1000000} minutes=${3:-20}
shift $(( $# < 3 ? $# : 3 ))
here=$(cd "$(dirname "$0")" && pwd)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for d in "$here"/corpus/*/; do targets+=("$(basename "$d")"); done
fi
out=${OUT_DIR:-$build/fuzz-findings}
mkdir -p "$out"
for t in "${targets[@]}"; do
  exe=$build/fuzz/$t
  [ -x "$exe" ] || { echo "no fuzzer $exe (build it first)"; exit 2; }
  new=$(mktemp -d)
  echo "== $t: up to $runs runs or $minutes min"
  (cd "$out" && "$exe" -runs="$runs" -max_total_time=$((minutes * 60)) -timeout=20 \
       -rss_limit_mb=2560 -malloc_limit_mb=2560 -print_final_stats=1 \
       "$new" "$here/corpus/$t" 2>&1 | tee "$out/$t.log" | grep -E "^(#[0-9]+ +DONE|==[0-9]+==|stat::|SUMMARY)" || true)
  # Keep only what adds coverage.
  merged=$(mktemp -d)
  "$exe" -merge=1 "$merged" "$here/corpus/$t" "$new" >/dev/null 2>&1 || true
  if [ -n "$(ls -A "$merged")" ]; then rm -rf "${here:?}/corpus/$t"; mv "$merged" "$here/corpus/$t"; fi
  rm -rf "$new" "$merged"
done
ls "$out" | grep -E "^(crash|timeout|oom|leak|slow-unit)-" && echo "findings above, in $out" || echo "no findings"
