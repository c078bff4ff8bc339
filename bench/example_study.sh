#!/usr/bin/env bash
# The worked example of docs/studies.md, generated (never typed): the Table 3.1-style
# EB-against-LS study on 40 systems per source, written to docs/results/studies/table31-eb-ls/
# (summary.txt, summary.json, study.json and the fit boxplot as SVG).
#
#   bench/example_study.sh [BAYESID] [SYSTEMS]      (default: build/bin/bayesid, 40)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
systems="${2:-40}"
out="$root/docs/results/studies/table31-eb-ls"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$cli" study --quiet --seed 1 --plot svg \
  --data "bank(systems=$systems, N=250, seed=1)" --data "bank(systems=$systems, N=500, seed=1)" \
  --estimator "EB=fir(n=100, kernel=dc) | ml | eb" --estimator "LS=fir(n=100) | ls" \
  --out "$work/study"
mkdir -p "$out"
for f in summary.txt summary.json study.json fit.svg; do cp "$work/study/$f" "$out/$f"; done
echo "wrote $out" >&2
