#!/usr/bin/env bash
# A fuzzing campaign: every harness of FUZZ_BUILD for RUNS executions (or at most
# MAX_SECONDS), from the checked-in seeds plus a kept working corpus, and its figures
# (executions, exec/s, coverage, features, corpus size, findings) as one JSON file.
#
#   tests/fuzz/campaign.sh FUZZ_BUILD RUNS MAX_SECONDS OUT.json [HARNESS...]
#
# Runs at the lowest CPU priority (nice 19; BAYESID_FUZZ_NICE sets another). A finding stops that harness (libFuzzer
# writes crash-*/timeout-*/oom-* under FUZZ_BUILD/findings/) and is listed in the file;
# each one is to become a regression seed in tests/fuzz/corpus/NAME and a test.
set -uo pipefail
build="$1" runs="$2" max="$3" out="$4"; shift 4
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
harnesses=("$@")
if [ ${#harnesses[@]} -eq 0 ]; then
  for h in "$build"/fuzz_*; do [ -x "$h" ] && harnesses+=("$(basename "$h" | sed 's/^fuzz_//')"); done
fi
sanitizers=$(sed -n 's/^BAYESID_FUZZ_SANITIZERS:[A-Z]*=//p' "$build/CMakeCache.txt" 2>/dev/null)
nice_level="${BAYESID_FUZZ_NICE:-19}"
mkdir -p "$build/findings"
entries=()
for name in "${harnesses[@]}"; do
  exe="$build/fuzz_$name" seeds="$root/tests/fuzz/corpus/$name" work="$build/corpus-fuzz_$name"
  log="$build/campaign-$name.log"
  mkdir -p "$work"
  echo "==> fuzzing $name: $runs runs (at most ${max}s)" >&2
  start=$(date +%s)
  LSAN_OPTIONS="suppressions=$root/tests/sanitizers/lsan.supp:print_suppressions=0" \
    nice -n "$nice_level" "$exe" -runs="$runs" -max_total_time="$max" -timeout=120 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$build/findings/$name-" "$work" "$seeds" >"$log" 2>&1
  rc=$?
  seconds=$(( $(date +%s) - start ))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -n1)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corpus=$(find "$work" -type f | wc -l)
  findings=$(find "$build/findings" -name "$name-*" -type f | wc -l)
  entries+=("$(printf '  "%s": {"executions": %s, "exec_per_s": %s, "seconds": %s, "coverage_edges": %s, "features": %s, "corpus_files": %s, "seed_files": %s, "findings": %s, "exit": %s}' \
    "$name" "${execs:-0}" "${rate:-0}" "$seconds" "${cov:-0}" "${ft:-0}" "$corpus" "$(find "$seeds" -type f | wc -l)" "$findings" "$rc")")
  echo "    $name: ${execs:-?} executions, ${rate:-?}/s, cov ${cov:-?}, corpus $corpus, findings $findings (exit $rc)" >&2
done
{
  echo "{"
  echo "  \"campaign\": \"libFuzzer + ${sanitizers:-address,undefined}, -runs=$runs, -max_total_time=$max, nice $nice_level\","
  echo "  \"date\": \"$(date -u +%Y-%m-%dT%H:%MZ)\","
  echo "  \"machine\": \"$(nproc) cores, $(sed -n 's/^model name\t*: //p' /proc/cpuinfo | head -n1), shared with other builds\","
  echo "  \"harnesses\": {"
  for i in "${!entries[@]}"; do
    sep=","; [ "$i" -eq $(( ${#entries[@]} - 1 )) ] && sep=""
    echo "  ${entries[$i]}$sep"
  done
  echo "  }"
  echo "}"
} >"$out"
echo "==> figures in $out" >&2
