#!/usr/bin/env bash
# The §5.6 study of thesis chapter 5 (Figs 5.2–5.4), generated into docs/results/ch5/:
# SYSTEMS armax records (eq. 5.39: 400 training + 1000 test samples), each estimated by
# arx(na=30, nb=30, kernel=ss) | ml | eb (σ² by low-bias least squares, ml's default) and by
# the same followed by the four stabilisations; scored by cod (5.40, on the test part),
# dominant_pole, ir_error (5.41: g and h), ir_error_g (its g half) and cod_true (the COD of the
# true model's predictor, Fig. 5.2's reference). bench/ch5_tables.py then keeps the records
# whose EB forward model is unstable and writes the tables (with the true model's row) and boxplots.
#
#   bench/ch5_study.sh [BAYESID] [SYSTEMS] [JOBS]   (default: build/bin/bayesid, 5000, 2)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
systems="${2:-5000}"
jobs="${3:-2}"
out="$root/docs/results/ch5"
# CH5_WORK=DIR keeps the study folder (runs.jsonl) there; default a temporary folder.
if [ -n "${CH5_WORK:-}" ]; then work="$CH5_WORK"; rm -rf "$work/study"; mkdir -p "$work"
else work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT; fi
arx="arx(na=30, nb=30, kernel=ss, horizon=1000) | ml | eb"   # g, h over the 1000 lags of (5.41)
start=$(date +%s.%N)
# --split: ⌊0.28572 · 1400⌋ = 400 training rows, the remaining 1000 are the test part.
"$cli" study --quiet --seed 1 --jobs "$jobs" --plot none --split 0.28572 \
  --data "armax(systems=$systems, seed=1)" \
  --estimator "EB=$arx" \
  --estimator "LMI=$arx | stabilize(method=lmi)" \
  --estimator "MLPF=$arx | stabilize(method=penalty)" \
  --estimator "MCMC-mean=$arx | stabilize(method=mcmc, estimate=mean)" \
  --estimator "MCMC-MAP=$arx | stabilize(method=mcmc, estimate=map)" \
  --metric cod --metric dominant_pole --metric ir_error --metric ir_error_g --metric cod_true --metric time \
  --out "$work/study" || [ $? -eq 8 ]   # 8: some runs failed (recorded, counted below)
end=$(date +%s.%N)
mkdir -p "$out"
cp "$work/study/study.json" "$work/study/summary.json" "$out/"
python3 "$root/bench/ch5_tables.py" "$work/study/runs.jsonl" "$out" "$(echo "$end - $start" | bc)" "$jobs"
echo "wrote $out" >&2
