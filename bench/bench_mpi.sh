#!/usr/bin/env bash
# bench_mpi.sh: distributed scaling figures (a benchmark, not a test).
#
#   bench/bench_mpi.sh BUILD_DIR [OUT_DIR]
#
# Strong scaling on this machine: 1 rank x 1 thread, 1 x 2 and 2 x 1 on the 96^3 shell
# case (examples/make_target_levels) and on the bunny at 3 levels: wall time per stage,
# peak memory and bytes sent per rank (from --report); 1 x 2 and 2 x 1 again with
# --per-rank (no join). Weak scaling: P = 1, 2, 4, 8 ranks
# (oversubscribed, so counts and per-rank work, not times) on a grid that grows with P.
#
# BENCH_WARM=1: before each run, two processes touch 2 GB of new memory each
# (bench/warm_memory.cpp says why: on a VM whose host takes freed pages back, a run's first
# touch of memory costs more than its work), so that the run's pages come backed.
set -euo pipefail
build=$(cd "$1" && pwd)
out=${2:-$(mktemp -d)}
mkdir -p "$out"
src=$(cd "$(dirname "$0")/.." && pwd)
hx="$build/hexrefine"
mpi=(mpirun --oversubscribe)
[ "$(id -u)" = 0 ] && mpi+=(--allow-run-as-root)
"$build/examples/make_target_levels" "$out/shell.vdb" 96 >/dev/null

run() {  # name ranks threads args...  (PER_RANK=1: a --per-rank set, no join)
  local name=$1 np=$2 t=$3
  shift 3
  local extra=()
  [ "${PER_RANK:-0}" = 1 ] && extra=(--per-rank)
  if [ "${BENCH_WARM:-0}" = 1 ]; then
    "$build/bench/warm_memory" 2048 >/dev/null &
    "$build/bench/warm_memory" 2048 >/dev/null
    wait
  fi
  if [ "$np" = 1 ]; then "$hx" "$@" "${extra[@]}" --threads "$t" -q --report "$out/$name.json" -o "$out/$name.exo"
  else "${mpi[@]}" -np "$np" "$hx" "$@" "${extra[@]}" --threads "$t" -q --report "$out/$name.json" -o "$out/$name.exo"; fi
  # Only the report is kept: gigabytes of meshes left in the page cache would have the
  # kernel write them back during the later runs' writes.
  rm -f "$out/$name".exo*
}

shell=(refine --dims 96,96,96 --target-levels "$out/shell.vdb")
bunny=(refine "$src/examples/data/bunny.obj" --levels 3 --cells 48 --keep inside)
# The configurations take turns, repetition by repetition: the machine's speed drifts
# over minutes (and runs leave its free memory in pieces), which three runs of one
# configuration in a row would count against it alone.
for c in shell bunny; do
  declare -n args=$c
  for rep in 1 2 3; do
    for cfg in "1 1" "1 2" "2 1"; do
      set -- $cfg
      run "${c}_${1}x${2}_$rep" "$1" "$2" "${args[@]}"
    done
    # The same with only per-rank files: nothing is joined on rank 0.
    for cfg in "1 2" "2 1"; do
      set -- $cfg
      PER_RANK=1 run "${c}_${1}x${2}_pr_$rep" "$1" "$2" "${args[@]}"
    done
  done
done
# Weak scaling: 32 x 32 x 32 base cells per rank, a rod at level 2 through every box.
for np in 1 2 4 8; do
  run "weak_$np" "$np" 1 refine --dims $((32 * np)),32,32 --refine-box 0,12,12:$((32 * np)),20,20=2
done
/usr/bin/python3 "$src/bench/bench_mpi_summary.py" "$out"
