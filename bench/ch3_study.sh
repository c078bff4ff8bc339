#!/usr/bin/env bash
# Thesis §3.5 (Table 3.1, Figs. 3.5, 3.7, 3.8), generated (never typed): `bayesid study` on the
# D4-like bank (`bank`: 30th-order systems, poles within 0.95, band-limited input [0, 0.8],
# SNR 1), N ∈ {250, 500, 2500}, n = 100, estimators
#
#   EB          fir(n=100, kernel=dc) | ml | eb  | confidence          (3.12, 3.22)
#   FBS         fir(n=100, kernel=dc) | ml | fbs | confidence          (Algorithm 1, 3.18)
#   OR_ASYMP    oe(orders=[2, 30]) | pem(select=oracle) | confidence(method=asymp)   (3.20)
#   OR_LIK      oe(orders=[2, 30]) | pem(select=oracle) | confidence(method=lik)     (3.21)
#   BIC_ASYMP   oe(orders=[2, 30]) | pem(select=bic)    | confidence(method=asymp)
#   BIC_LIK     oe(orders=[2, 30]) | pem(select=bic)    | confidence(method=lik)
#
# scored by fit (3.27), coverage (3.28) and size (3.29), α = 0.95. Writes DOCS/results/ch3/:
# summary.txt and summary.json (the tables), fit.svg, coverage.svg, size.svg (the boxplots of
# Figs. 3.5, 3.7, 3.8), study.json (the canonical study: `bayesid study --study` reruns it)
# and run.txt (what was run: systems, estimators, workers, seconds). CH3_OUT=DIR writes elsewhere.
# The 200-system study takes hours on 2 cores; it can be run in parts: CH3_WORK=DIR keeps the
# study folder in DIR (rerunning resumes it, `bayesid study`'s own resume) and CH3_SECONDS=S
# stops it after S seconds (SIGTERM: the runs in flight finish, the rest wait for the next
# rerun); the tables are written to DOCS only when every run is done (exit 9 otherwise).
#
#   bench/ch3_study.sh [SYSTEMS] [JOBS] [BAYESID]     (default: 200 systems, 2 workers, build/bin/bayesid)
#
# The PEM estimators need the `oe` model and the `pem` stage (branch pem); when this build
# has none, the script says so and runs the Bayesian half only (BAYES_ONLY=1 forces that).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
systems="${1:-200}"
jobs="${2:-2}"
cli="${3:-$root/build/bin/bayesid}"
out="${CH3_OUT:-$root/docs/results/ch3}"
if [ -n "${CH3_WORK:-}" ]; then
  work="$CH3_WORK"
  mkdir -p "$work"
else
  work="$(mktemp -d)"
  trap 'rm -rf "$work"' EXIT
fi
limit=()
[ -n "${CH3_SECONDS:-}" ] && limit=(timeout --foreground --preserve-status -s TERM "$CH3_SECONDS")

estimators=(
  --estimator "EB=fir(n=100, kernel=dc) | ml | eb | confidence(alpha=0.95)"
  --estimator "FBS=fir(n=100, kernel=dc) | ml | fbs(sampler=am, prior=uniform) | confidence(alpha=0.95)"
)
half="all six sets"
if [ "${BAYES_ONLY:-0}" != 1 ] &&
   "$cli" explain "oe(orders=[2, 30]) | pem(select=oracle) | confidence(method=asymp)" >/dev/null 2>&1; then
  for sel in oracle:OR bic:BIC; do
    for method in asymp:ASYMP lik:LIK; do
      estimators+=(--estimator "${sel#*:}_${method#*:}=oe(orders=[2, 30]) | pem(select=${sel%%:*}) | confidence(method=${method%%:*}, alpha=0.95)")
    done
  done
else
  half="the Bayesian half only (EB, FBS): the build that ran it had no oe/pem"
  echo "ch3_study: $half" >&2
fi

start=$(date +%s)
rc=0
"${limit[@]}" "$cli" study --quiet --seed 1 --plot svg --jobs "$jobs" \
  --data "bank(systems=$systems, N=250, seed=1)" \
  --data "bank(systems=$systems, N=500, seed=1)" \
  --data "bank(systems=$systems, N=2500, seed=1)" \
  "${estimators[@]}" --metric fit --metric coverage --metric size \
  --out "$work/study" || rc=$?
seconds=$(( $(date +%s) - start ))
# 8: every run done, some failed (listed in runs.jsonl, left out of the tables): complete.
if [ "$rc" -ne 0 ] && [ "$rc" -ne 8 ]; then
  done_runs=$(wc -l < "$work/study/runs.jsonl" 2>/dev/null || echo 0)
  echo "ch3_study: stopped (exit $rc) after $seconds s with $done_runs runs in $work/study; rerun with" \
       "CH3_WORK=$work to continue (nothing written to $out)" >&2
  exit "$rc"
fi

mkdir -p "$out"
for f in summary.txt summary.json study.json fit.svg coverage.svg size.svg; do cp "$work/study/$f" "$out/$f"; done
{
  echo "bench/ch3_study.sh $systems $jobs — $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "systems per data length: $systems (the thesis: 200); estimators: $half"
  echo "workers: $jobs on $(nproc) cores (load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)); wall time: ${seconds} s (of the last part when run in parts, CH3_WORK)"
  echo "thesis Table 3.1 (mean fit, 200 systems): OR 71.4/78.3/88.8, BIC 56.3/67.1/74.8, EB 69.9/77.6/87.1, FBS 68.3/76.8/85.9"
} > "$out/run.txt"
if [ "$half" = "all six sets" ]; then python3 "$root/bench/ch3_relations.py" "$out/summary.json"; fi  # → relations.md
echo "wrote $out" >&2
