#!/usr/bin/env bash
# ./run bench [NAME...]: run the benchmarks (default: all) from the build folder $1.
set -euo pipefail
build="$1"; shift
names=("$@")
[ ${#names[@]} -eq 0 ] && names=(batch study)
for name in "${names[@]}"; do
  exe="$build/bin/bench_$name"
  [ -x "$exe" ] || { echo "bench: no benchmark named '$name' (have: $(ls "$build/bin" | sed -n 's/^bench_//p' | tr '\n' ' '))" >&2; exit 2; }
  "$exe"
done
