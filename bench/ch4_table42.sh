#!/usr/bin/env bash
# Thesis Tables 4.2–4.3 / Fig. 4.4, generated (never typed): the time-varying bank of §4.4
# (tvbank: a D4 system for samples 1..1000, the same system with two added poles and zeros
# from 1001 on, N = 3000, SNR 1, truth g@1 and g@1001), init 300, T = 10, TC n = 100:
#   Table 4.2  the 1-step updates under FF 0.998 (SGP, BB, BFGS, EM): fit averaged over the
#              updates of each record, cumulative update time;
#   Fig. 4.4   fits at k = 300, 1000, 1100, 1800, 3000 of TC FF, TC est FF (from 0.995),
#              TC W (800), their OPT versions (FF, W), PPEM BIC and PPEM OR (rpem over
#              oe(orders=[1, 20]), forgetting 0.998);
#   Table 4.3  cumulative time of each after k = 3000.
# Each record is written by `bayesid simulate` (with its time-varying truth file, columns
# g@1 and g@1001), and every estimator streamed over it by `bayesid online` (niced, JOBS at a time). Output: docs/results/ch4/table42/
# (summary.md, summary.json, runs.jsonl, SYSTEMS).
#
#   bench/ch4_table42.sh [BAYESID] [SYSTEMS] [JOBS]    (default: build/bin/bayesid, 10, 2)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
systems="${2:-10}"
jobs="${3:-2}"
out="${CH4_OUT:-$root/docs/results/ch4/table42}"
# CH4_WORK=DIR keeps the runs in DIR and reuses the finished ones (a rerun redoes only the
# missing or failed runs); by default a temporary folder.
if [ -n "${CH4_WORK:-}" ]; then
  work="$CH4_WORK"; mkdir -p "$work"
else
  work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
fi
bank="tvbank(systems=$systems, N=3000, switch=1000, snr=1, truth_length=100, seed=44"
# One simulate: each record's truth file has the two regimes, columns g@1 and g@1001.
[ -d "$work/records" ] || "$cli" simulate --spec "$bank)" --out "$work/records" 2>/dev/null
tc="fir(n=100, kernel=tc) | online(every=10, init=300"
rp="oe(orders=[1, 20], n=100) | rpem(forget=0.998, every=10, init=300"
cat > "$work/estimators" <<EOS
TC_SGP_FF	$tc, update=sgp, forget=ff, gamma=0.998)
TC_BB_FF	$tc, update=bb, forget=ff, gamma=0.998)
TC_BFGS_FF	$tc, update=bfgs, forget=ff, gamma=0.998)
TC_EM_FF	$tc, update=em, forget=ff, gamma=0.998)
TC_estFF	$tc, update=sgp, forget=estimate, gamma=0.995)
TC_W	$tc, update=sgp, forget=window, window=800)
OPT_FF	$tc, update=opt, forget=ff, gamma=0.998)
OPT_W	$tc, update=opt, forget=window, window=800)
PPEM_BIC	$rp, select=bic)
PPEM_OR	$rp, select=oracle)
EOS
# One line per (record, estimator): "i<TAB>name<TAB>spec".
: > "$work/jobs"
for i in $(seq 1 "$systems"); do
  while IFS=$'\t' read -r name spec; do printf '%03d\t%s\t%s\n' "$i" "$name" "$spec" >> "$work/jobs"; done < "$work/estimators"
done
export cli work
run_one() {
  IFS=$'\t' read -r i name spec <<< "$1"
  # done before (CH4_WORK): the final line with the result is there
  if [ -s "$work/$i.$name.json" ] && grep -q '"updates"' "$work/$i.$name.json"; then return 0; fi
  nice -n 10 "$cli" online --spec "$spec" --data "$work/records/$i.csv" --truth "$work/records/$i.truth.csv" 2>"$work/$i.$name.err" |
    tail -n 1 > "$work/$i.$name.json"
}
export -f run_one
tr '\n' '\0' < "$work/jobs" | xargs -0 -P "$jobs" -I{} bash -c 'run_one "$1"' _ {}
mkdir -p "$out"
python3 - "$work" "$out" "$systems" <<'PY'
import json, os, statistics, sys
work, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
names = [l.split("\t")[0] for l in open(f"{work}/estimators")]
ks = [300, 1000, 1100, 1800, 3000]
runs, table, failed = [], {}, []
for name in names:
    fits = {k: [] for k in ks}
    avg, cum = [], []
    for i in range(1, n + 1):
        try:
            r = json.load(open(f"{work}/{i:03}.{name}.json"))
            ups = r["updates"]
        except (ValueError, KeyError):  # the run failed: said below, not in the statistics
            err = open(f"{work}/{i:03}.{name}.err").read().strip() if os.path.exists(f"{work}/{i:03}.{name}.err") else ""
            failed.append({"record": i, "estimator": name, "error": err.splitlines()[-1] if err else "no result"})
            continue
        at = {u["k"]: u.get("fit") for u in ups}
        for k in ks:
            fits[k].append(at[k])
        avg.append(statistics.fmean(u["fit"] for u in ups))
        info = r.get("online") or r.get("rpem")
        cum.append(info["cumulative_seconds"])
        runs.append({"record": i, "estimator": name, "fits": {str(k): at[k] for k in ks},
                     "mean_fit": avg[-1], "cumulative_seconds": cum[-1]})
    sd = lambda v: statistics.stdev(v) if len(v) > 1 else 0.0
    table[name] = {"fit_at": {str(k): {"mean": statistics.fmean(fits[k]), "median": statistics.median(fits[k]),
                                       "std": sd(fits[k])} for k in ks},
                   "mean_fit": {"mean": statistics.fmean(avg), "std": sd(avg)},
                   "cumulative_seconds": {"mean": statistics.fmean(cum), "median": statistics.median(cum),
                                          "std": sd(cum)}}
with open(f"{out}/runs.jsonl", "w") as f:
    for r in runs:
        f.write(json.dumps(r) + "\n")
json.dump({"systems": n, "ks": ks, "estimators": table, "failed": failed}, open(f"{out}/summary.json", "w"), indent=2)
m = lambda name, k: table[name]["fit_at"][str(k)]["mean"]
lines = [f"# Thesis §4.4 on {n} systems of tvbank (generated by bench/ch4_table42.sh)", "",
         "## Table 4.2: 1-step updates under FF 0.998 (fit averaged over the updates; cumulative update seconds)", "",
         "| estimator | fit mean | fit std | time mean [s] | time std [s] |", "|---|---|---|---|---|"]
for name in ["TC_SGP_FF", "TC_BB_FF", "TC_BFGS_FF", "TC_EM_FF"]:
    t = table[name]
    lines.append(f"| {name} | {t['mean_fit']['mean']:.2f} | {t['mean_fit']['std']:.2f} | "
                 f"{t['cumulative_seconds']['mean']:.3f} | {t['cumulative_seconds']['std']:.3f} |")
lines += ["", "## Fig. 4.4: mean impulse-response fit at k", "",
          "| estimator | " + " | ".join(f"k={k}" for k in ks) + " |", "|---" * (len(ks) + 1) + "|"]
for name in ["TC_SGP_FF", "TC_estFF", "TC_W", "OPT_FF", "OPT_W", "PPEM_BIC", "PPEM_OR"]:
    lines.append(f"| {name} | " + " | ".join(f"{m(name, k):.2f}" for k in ks) + " |")
lines += ["", "## Table 4.3: cumulative time after k = 3000 [s]", "", "| estimator | mean | std |", "|---|---|---|"]
for name in ["OPT_FF", "TC_SGP_FF", "TC_estFF", "OPT_W", "TC_W", "PPEM_OR", "PPEM_BIC"]:
    t = table[name]["cumulative_seconds"]
    lines.append(f"| {name} | {t['mean']:.3f} | {t['std']:.3f} |")
tc = ["TC_SGP_FF", "TC_estFF", "TC_W"]
rel = [
    ("the TC methods beat PPEM BIC at every k (means)", all(m(t, k) > m("PPEM_BIC", k) for t in tc for k in ks)),
    ("after the switch FF recovers faster than W (k = 1100)", m("TC_SGP_FF", 1100) > m("TC_W", 1100)),
    ("est-FF is best of the TC methods at regime (k = 1000 and 3000)",
     all(m("TC_estFF", k) >= max(m(t, k) for t in tc) for k in [1000, 3000])),
    ("SGP has the best fit/time of the 1-step updates (fit within 0.5 of the best, least time)",
     table["TC_SGP_FF"]["mean_fit"]["mean"] >= max(table[x]["mean_fit"]["mean"] for x in ["TC_BB_FF", "TC_BFGS_FF", "TC_EM_FF"]) - 0.5
     and table["TC_SGP_FF"]["cumulative_seconds"]["mean"] <= min(table[x]["cumulative_seconds"]["mean"] for x in ["TC_BB_FF", "TC_BFGS_FF"])),
    ("1-step ≈ OPT (|FF − OPT FF| < 2 at every k)", all(abs(m("TC_SGP_FF", k) - m("OPT_FF", k)) < 2 for k in ks)),
    ("PPEM OR beats TC after the switch (k = 1100)", m("PPEM_OR", 1100) > m("TC_SGP_FF", 1100)),
]
lines += ["", f"Failed runs: {len(failed)} of {n * len(names)}" + ("" if not failed else ":"), ""]
lines += [f"- record {f['record']}, {f['estimator']}: {f['error']}" for f in failed]
lines += ["", "## The thesis' relations on these systems", ""]
lines += [f"- {'holds' if ok else 'does not hold'}: {text}" for text, ok in rel]
open(f"{out}/summary.md", "w").write("\n".join(lines) + "\n")
json.dump({"relations": [{"relation": t, "holds": bool(ok)} for t, ok in rel]}, open(f"{out}/relations.json", "w"), indent=2)
PY
echo "$systems systems" > "$out/SYSTEMS"
echo "wrote $out" >&2
