#!/usr/bin/env bash
# ./run bench [NAME...]: run the benchmarks (default: all) from the build folder $1.
set -euo pipefail
build="$1"; shift
names=("$@")
[ ${#names[@]} -eq 0 ] && names=(batch study)
for name in "${names[@]}"; do
  # A name is the executable bench_NAME and/or a group bench_NAME_* (uncertainty:
  # bench_uncertainty_fbs, bench_uncertainty_pem, ...), each run in name order.
  exes=()
  for exe in "$build/bin/bench_$name" "$build/bin/bench_${name}_"*; do [ -x "$exe" ] && exes+=("$exe"); done
  [ ${#exes[@]} -gt 0 ] || { echo "bench: no benchmark named '$name' (have: $(ls "$build/bin" | sed -n 's/^bench_//p' | tr '\n' ' '))" >&2; exit 2; }
  for exe in "${exes[@]}"; do "$exe"; done
done
