#!/usr/bin/env bash
# Thesis Table 4.1 / Fig. 4.1 (final fits), generated (never typed): the §4.2.3 systems
# (bank method=dt — drss-like, as MATLAB drmodel —, orders 5–10, poles |z| < 0.95,
# band-limited input [0, 0.8], SNR 5, N = 5000), T = 10, TC, n = 80: OPT and the 1-step
# updates of λ and β (SGP, BB, BFGS, EM) and of λ only (SGP, BB, BFGS, EM2, EM1), through
# `bayesid study`; written to docs/results/ch4/table41/ (summary.txt, summary.json,
# study.json, boxplots). `update_seconds` is the thesis's Table 4.1 figure, the updates' own
# cumulative time after the initial fit (online.cumulative_seconds); `time` is the whole
# run (the initial fit on the first 300 samples included).
#
#   bench/ch4_table41.sh [BAYESID] [SYSTEMS] [JOBS]    (default: build/bin/bayesid, 200, 2)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
systems="${2:-200}"
jobs="${3:-2}"
out="$root/docs/results/ch4/table41"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
on="fir(n=80, kernel=tc) | online(every=10, init=300"
"$cli" study --quiet --seed 1 --plot svg --jobs "$jobs" \
  --data "S423=bank(systems=$systems, N=5000, method=dt, order=10, min_order=5, snr=5, truth_length=80, seed=423)" \
  --estimator "OPT=$on, update=opt)" \
  --estimator "SGP=$on, update=sgp)" --estimator "BB=$on, update=bb)" \
  --estimator "BFGS=$on, update=bfgs)" --estimator "EM=$on, update=em)" \
  --estimator "SGP_l=$on, update=sgp, hyper=scale)" --estimator "BB_l=$on, update=bb, hyper=scale)" \
  --estimator "BFGS_l=$on, update=bfgs, hyper=scale)" --estimator "EM2_l=$on, update=em2, hyper=scale)" \
  --estimator "EM1_l=$on, update=em1, hyper=scale)" \
  --metric fit --metric update_seconds --metric time \
  --out "$work/study" || { rc=$?; [ "$rc" -eq 8 ] || exit "$rc"; }  # 8: some runs failed (kept, listed)
mkdir -p "$out"
for f in summary.txt summary.json study.json; do cp "$work/study/$f" "$out/$f"; done
# The failed runs, one line each (estimator, record, error), for the reader of the summary.
python3 - "$work/study/runs.jsonl" > "$out/failures.txt" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if r.get("status") != "ok":
        print(r.get("estimator"), r.get("record"), r.get("status"), r.get("error"), sep="\t")
PY
cp "$work/study/"*.svg "$out/" 2>/dev/null || true
echo "$systems systems" > "$out/SYSTEMS"
echo "wrote $out" >&2
