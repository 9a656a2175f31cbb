#!/usr/bin/env bash
# A short fuzzing run for ctest: every saved input of the corpus, then SECONDS of new
# ones. New inputs go to a scratch directory, so the saved corpus is left as it is.
# usage: run_short.sh FUZZER CORPUS_DIR SECONDS
set -euo pipefail
fuzzer=$1 corpus=$2 seconds=$3
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cd "$scratch"  # crash-* files land here, printed below
status=0
"$fuzzer" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2560 -malloc_limit_mb=2560 \
          -print_final_stats=1 "$scratch" "$corpus" 2>&1 | tail -n 40 || status=$?
exit $status
