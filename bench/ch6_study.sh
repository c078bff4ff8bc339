#!/usr/bin/env bash
# Thesis §6.5 (Figs 6.4–6.5), generated (never typed): online inverse-dynamics learning on the
# iCub-like arm. For each model of §6.3.2 (P, NP-ML, NP-VS, SP-ML, SP2-ML, SP2-VS, SPK-ML) and the
# derivative-free models of §6.4 (NP-ML-FVA, NP-ML-FSF with k = 2, 3, 4 features):
#   initialisation  η (ml or vs) and θ̂_0 on the first 1000 XY samples  (ml(samples=1000))
#   stage 1         rls over the other 9000 XY samples                   (rls over the record)
#   stage 2         5 XZ subsets of 2000 samples, each from θ̂¹           (one run per subset on
#                   XY ++ subset: the rls state after XY is θ̂¹)
# with the horizon index ε_t (6.61), T = 25 (one circle), per output; ε^F and ε^T average the
# forces and the moments. Written to docs/results/ch6/: summary.md (steady-state medians after
# 30 s, the first-60-s means, the thesis's relations), epsilon.csv (stage 2, averaged over the
# subsets), epsilon.svg (Figs 6.4, 6.6, 6.8), steady.svg (Figs 6.5, 6.7, 6.9). CH6_MODELS=A,B runs a
# subset of the labels; CH6_WORK=DIR keeps the runs in DIR and a rerun does only the missing ones.
#
#   bench/ch6_study.sh [BAYESID] [D] [JOBS]    (default: build/bin/bayesid, 200 features, 2)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
d="${2:-200}"
jobs="${3:-2}"
out="${CH6_OUT:-$root/docs/results/ch6}"
# CH6_WORK=DIR keeps the runs in DIR: a rerun does only the missing ones (a finished run's
# result is kept, so change DIR when the binaries' numerics change).
if [ -n "${CH6_WORK:-}" ]; then
  work="$CH6_WORK"
  mkdir -p "$work"
else
  work="$(mktemp -d)"
  trap 'rm -rf "$work"' EXIT
fi
[ -f "$work/xy/001.csv" ] || "$cli" simulate --spec "arm(samples=10000, trajectory=xy, seed=1)" --out "$work/xy" >/dev/null
[ -f "$work/xz/001.csv" ] || "$cli" simulate --spec "arm(samples=10000, trajectory=xz, seed=2)" --out "$work/xz" >/dev/null
# XY ++ XZ subset i (2000 samples each): the records of stage 2.
python3 - "$work" <<'PY'
import math, os, sys
work = sys.argv[1]
xy = open(f"{work}/xy/001.csv").read().splitlines()
xz = open(f"{work}/xz/001.csv").read().splitlines()
if os.environ.get("CH6_OUTPUTS", "raw") == "rms":
    # Each output's RMS over the first 1000 samples (what the protocol may use): the models'
    # output_scale= (below).
    head = xy[0].split(",")
    outs = [head.index(c) for c in ("fx", "fy", "fz", "mx", "my", "mz")]
    first = [[float(x) for x in r.split(",")] for r in xy[1:1001]]
    rms = {c: math.sqrt(sum(r[c] ** 2 for r in first) / len(first)) for c in outs}
    with open(f"{work}/output_rms", "w") as f:
        f.write(" ".join(f"{rms[c]:.6g}" for c in outs) + "\n")
for i in range(5):
    with open(f"{work}/run{i + 1}.csv", "w") as f:
        f.write("\n".join(xy + xz[1 + 2000 * i:1 + 2000 * (i + 1)]) + "\n")
PY
robot="robot='icub-right-arm'"
state="q1,q2,q3,q4,dq1,dq2,dq3,dq4,ddq1,ddq2,ddq3,ddq4"
positions="q1,q2,q3,q4"
# One τ serves every input of the features (6.14), and q, q̇, q̈ differ in scale by a factor of
# about 25 on this arm. The thesis gives the features the raw inputs, and so does this study by
# default. CH6_SCALE=std divides every input of the features by its standard deviation over the
# initialisation samples (the first 1000, which the protocol may use; rff's scale=), the
# derivative-free models' positions likewise; the RBD parts read the raw inputs, and a row
# NP-ML-unscaled keeps NP-ML on the raw inputs beside them (left out of the relations).
scales() {  # scales COLUMNS: "scale=[s1, ..., sn], " of the first 1000 rows of run1.csv
  [ "${CH6_SCALE:-none}" = std ] || return 0
  python3 - "$work/run1.csv" "$1" <<'PY'
import csv, statistics, sys
rows = csv.reader(open(sys.argv[1]))
head = next(rows)
cols = [head.index(c) for c in sys.argv[2].split(",")]
data = [r for _, r in zip(range(1000), rows)]
print("scale=[" + ", ".join(f"{statistics.stdev(float(r[c]) for r in data):.6g}" for c in cols) + "], ", end="")
PY
}
xs="$(scales "$state")"
qs="$(scales "$positions")"
# P has one π for the six outputs (the thesis's model, one σ²); P-per-output, beside it, one π
# per output channel (not one robot: each component of the wrench gets its own inertias).
# SP2's π̂ (least squares) comes from the same first 1000 samples (rls(mean_samples=1000)); SPK
# has one π for every output too (π ~ N(0, γ²I) integrated out, learnt online with α), and
# SPK-ML-per-output, beside it, one channel per output ([π; α_k] each). The derivative-free models (§6.4) read the positions only; M = 10
# lags and k = 3 features as the thesis, k = 2 and 4 for Fig. 6.8.
fd="ts=0.05, lags=10"
cat > "$work/models" <<EOS
P	$state	rbd($robot) | ml(samples=1000) | rls(horizon=25)
P-per-output	$state	rbd($robot, pi=per_output) | ml(samples=1000) | rls(horizon=25)
NP-ML	$state	rff(d=$d, ${xs}tau=3) | ml(samples=1000) | rls(horizon=25)
NP-VS	$state	rff(d=$d, ${xs}tau=3) | vs(samples=1000) | rls(horizon=25)
SP-ML	$state	rff(d=$d, ${xs}tau=3, rbd=mean, $robot) | ml(samples=1000) | rls(horizon=25)
SP2-ML	$state	rff(d=$d, ${xs}tau=3, rbd=ls, $robot) | ml(samples=1000) | rls(horizon=25, mean_samples=1000)
SP2-VS	$state	rff(d=$d, ${xs}tau=3, rbd=ls, $robot) | vs(samples=1000) | rls(horizon=25, mean_samples=1000)
SPK-ML	$state	rff(d=$d, ${xs}tau=3, rbd=kernel, $robot) | ml(samples=1000) | rls(horizon=25)
SPK-ML-per-output	$state	rff(d=$d, ${xs}tau=3, rbd=kernel, pi=per_output, $robot) | ml(samples=1000) | rls(horizon=25)
NP-ML-FVA	$positions	rff(d=$d, ${qs}tau=3, locations=fva, $fd) | ml(samples=1000) | rls(horizon=25)
NP-ML-FSF	$positions	rff(d=$d, ${qs}tau=3, locations=fsf, features=3, $fd) | ml(samples=1000) | rls(horizon=25)
NP-ML-FSF-k2	$positions	rff(d=$d, ${qs}tau=3, locations=fsf, features=2, $fd) | ml(samples=1000) | rls(horizon=25)
NP-ML-FSF-k4	$positions	rff(d=$d, ${qs}tau=3, locations=fsf, features=4, $fd) | ml(samples=1000) | rls(horizon=25)
EOS
[ -n "$xs" ] && printf 'NP-ML-unscaled\t%s\t%s\n' "$state" "rff(d=$d, tau=3) | ml(samples=1000) | rls(horizon=25)" >> "$work/models"
# CH6_OUTPUTS=rms gives every model output_scale=[s_1, …, s_6], each output's RMS over the first
# 1000 samples (the forces' are 6–17 N, the moments' 0.6–1.2 N·m, and one σ² serves the six
# outputs): the models of y_k/s_k, an RBD part's rows Ψ_k/s_k (π stays the robot's; plugin API 12).
# ε_t is per-output scale invariant, so the figures compare with the raw run's.
if [ "${CH6_OUTPUTS:-raw}" = rms ]; then
  os="output_scale=[$(sed 's/ /, /g' "$work/output_rms")], "
  # (not the per-output variants: each output channel has its own σ² there, which a divisor leaves alone)
  awk -F'\t' -v OFS='\t' -v os="$os" 'index($3, "pi=per_output") == 0 { sub(/^(rbd|rff)\(/, "&" os, $3) } { print }' \
    "$work/models" > "$work/models.keep" &&
    mv "$work/models.keep" "$work/models"
fi
if [ -n "${CH6_MODELS:-}" ]; then  # a comma-separated subset, e.g. CH6_MODELS=P,NP-ML
  awk -F'\t' -v keep="$CH6_MODELS" 'BEGIN { n = split(keep, k, ","); for (i = 1; i <= n; i++) want[k[i]] = 1 } want[$1]' \
    "$work/models" > "$work/models.keep" && mv "$work/models.keep" "$work/models"
fi
export cli work
run_one() {
  IFS=$'\t' read -r name i inputs spec <<< "$1"
  [ -f "$work/$name.$i.json" ] && [ -f "$work/$name.$i.seconds" ] && return 0  # CH6_WORK: done before
  rm -f "$work/$name.$i.failed"
  local start end
  start=$(date +%s.%N)
  nice -n 10 "$cli" fit --spec "$spec" --data "$work/run$i.csv" \
    --input "$inputs" --output fx,fy,fz,mx,my,mz \
    --out "$work/$name.$i.json" 2>"$work/$name.$i.err" || echo "failed" > "$work/$name.$i.failed"
  end=$(date +%s.%N)
  awk -v a="$start" -v b="$end" 'BEGIN { printf "%.3f\n", b - a }' > "$work/$name.$i.seconds"
}
export -f run_one
# Run 1 of every model first. The five records share their first 1000 samples, so
# ml(samples=1000) finds the same η and σ² on each: runs 2–5 of a shared-output model take
# them from run 1 through fixed(...) (the same bits of θ̂, 5× less tuning); the per-output
# variants (one η per output channel) tune on every run.
: > "$work/jobs"
while IFS=$'\t' read -r name inputs spec; do printf '%s\t1\t%s\t%s\n' "$name" "$inputs" "$spec" >> "$work/jobs"; done < "$work/models"
tr '\n' '\0' < "$work/jobs" | xargs -0 -P "$jobs" -I{} bash -c 'run_one "$1"' _ {}
python3 - "$work" <<'PY'
import json, os, sys
work = sys.argv[1]
with open(f"{work}/jobs", "w") as out:
    for line in open(f"{work}/models").read().splitlines():
        name, inputs, spec = line.split("\t")
        first = f"{work}/{name}.1.json"
        later = spec
        if "ml(samples=1000)" in spec and os.path.exists(first):
            r = json.load(open(first))
            if r.get("shared_outputs"):
                o = r["outputs"][0]
                fixed = ", ".join(f"{k}={o['hyperparameters'][k]:.17g}" for k in o["hyperparameter_order"])
                later = spec.replace("ml(samples=1000)", f"fixed({fixed}, sigma2={o['sigma2']:.17g})")
        for i in range(2, 6):
            out.write(f"{name}\t{i}\t{inputs}\t{later}\n")
PY
tr '\n' '\0' < "$work/jobs" | xargs -0 -P "$jobs" -I{} bash -c 'run_one "$1"' _ {}
mkdir -p "$out"
python3 - "$work" "$out" "$d" <<'PY'
import json, os, statistics, sys
work, out, d = sys.argv[1], sys.argv[2], sys.argv[3]
models = [l.split("\t")[0] for l in open(f"{work}/models").read().splitlines()]
specs = {l.split("\t")[0]: l.split("\t")[2] for l in open(f"{work}/models").read().splitlines()}
XY, T, RATE = 10000, 25, 20.0
def epsilon(r):
    """ε_t per output: rows t = 1..N−T (one column per output)."""
    if "outputs" in r and "diagnostics" not in r:  # one channel per output (the per-output variants)
        cols = [o["diagnostics"]["rls"]["epsilon"] for o in r["outputs"]]
        return [[c[t][0] for c in cols] for t in range(len(cols[0]))]
    return r["diagnostics"]["rls"]["epsilon"]
series, stage1, seconds, failed = {}, {}, {}, {}
for m in models:
    runs, secs = [], []
    for i in range(1, 6):
        if os.path.exists(f"{work}/{m}.{i}.failed"):
            failed.setdefault(m, []).append(open(f"{work}/{m}.{i}.err").read().strip())
            continue
        e = epsilon(json.load(open(f"{work}/{m}.{i}.json")))
        # stage 2: θ̂_t for t = XY + s (s XZ samples seen), row t − 1
        f = [sum(row[:3]) / 3 for row in e]
        q = [sum(row[3:]) / 3 for row in e]
        runs.append((f[XY - 1:], q[XY - 1:]))
        if i == 1:
            stage1[m] = (f[999:XY - 1], q[999:XY - 1])
        secs.append(float(open(f"{work}/{m}.{i}.seconds").read()))
    if not runs:
        continue
    L = min(len(r[0]) for r in runs)
    series[m] = ([statistics.fmean(r[0][s] for r in runs) for s in range(L)],
                 [statistics.fmean(r[1][s] for r in runs) for s in range(L)])
    # Run 1 tunes (ml or vs) and runs rls; runs 2–5 of a shared-output model only run rls.
    seconds[m] = (secs[0], statistics.median(secs[1:]) if len(secs) > 1 else float("nan"))
steady = int(30 * RATE)
first60 = int(60 * RATE)
def med(x): return statistics.median(x) if x else float("nan")
def mean(x): return statistics.fmean(x) if x else float("nan")
table = {}
for m, (f, q) in series.items():
    table[m] = {"steady_F_median": med(f[steady:]), "steady_T_median": med(q[steady:]),
                "steady_F_q25": statistics.quantiles(f[steady:], n=4)[0], "steady_F_q75": statistics.quantiles(f[steady:], n=4)[2],
                "steady_T_q25": statistics.quantiles(q[steady:], n=4)[0], "steady_T_q75": statistics.quantiles(q[steady:], n=4)[2],
                "first60_F_mean": mean(f[:first60]), "first60_T_mean": mean(q[:first60]),
                "stage1_F_median": med(stage1.get(m, ([], []))[0]), "stage1_T_median": med(stage1.get(m, ([], []))[1]),
                "seconds_run1": seconds[m][0], "seconds_later_median": seconds[m][1], "spec": specs[m]}
with open(f"{out}/epsilon.csv", "w") as fh:
    fh.write("t_s," + ",".join(f"{m}_F,{m}_T" for m in series) + "\n")
    L = min(len(v[0]) for v in series.values())
    for s in range(L):
        fh.write(f"{s / RATE:.2f}," + ",".join(f"{series[m][0][s]:.6g},{series[m][1][s]:.6g}" for m in series) + "\n")
def ok(x): return x == x  # not NaN
t = table
rel = []
# One π per output channel, or the raw inputs: beside the thesis' models, not among them.
variants = ("P-per-output", "SPK-ML-per-output", "NP-ML-unscaled")
others = [m for m in t if not m.startswith("P") and m not in variants]  # §6.3's other models
if "P" in t and others:
    rel.append(("P is the worst (steady-state medians of ε^F and ε^T)",
                all(t["P"][k] > t[m][k] for m in others for k in ("steady_F_median", "steady_T_median"))))
for a, b in (("NP-ML", "NP-VS"), ("SP2-ML", "SP2-VS")):
    if a in t and b in t:
        rel.append((f"{a} better than {b} in the first 60 s (mean ε^F and ε^T)",
                    all(t[a][k] < t[b][k] for k in ("first60_F_mean", "first60_T_mean"))))
best = [m for m in ("SP-ML", "SPK-ML") if m in t]
rest = [m for m in t if m not in best and not m.startswith("NP-ML-F") and m not in variants]  # §6.3's models only
if best and rest:
    rel.append(("SP-ML and SPK-ML are the best of §6.3's models (steady-state medians)",
                all(t[b][k] <= min(t[m][k] for m in rest) for b in best for k in ("steady_F_median", "steady_T_median"))))
if best and rest:
    rel.append(("SP-ML and SPK-ML are the best of §6.3's models in the first 60 s (mean ε^F and ε^T)",
                all(t[b][k] <= min(t[m][k] for m in rest) for b in best for k in ("first60_F_mean", "first60_T_mean"))))
if all(m in t for m in ("NP-ML", "NP-ML-FVA", "NP-ML-FSF")):
    rel.append(("NP-ML-FSF ≤ NP-ML-FVA < NP-ML (steady-state medians of ε^F and ε^T; ≤ within 10%)",
                all(t["NP-ML-FSF"][k] <= 1.1 * t["NP-ML-FVA"][k] and t["NP-ML-FVA"][k] < t["NP-ML"][k]
                    for k in ("steady_F_median", "steady_T_median"))))
    rel.append(("NP-ML far worse than both derivative-free models right after the switch to XZ (first-60-s means)",
                all(t["NP-ML"][k] > 1.5 * max(t["NP-ML-FVA"][k], t["NP-ML-FSF"][k])
                    for k in ("first60_F_mean", "first60_T_mean"))))
if all(m in t for m in ("NP-ML-FSF", "NP-ML-FSF-k2", "NP-ML-FSF-k4")):
    k2, k3, k4 = t["NP-ML-FSF-k2"], t["NP-ML-FSF"], t["NP-ML-FSF-k4"]
    rel.append(("FSF: k = 3 ≈ k = 4 < k = 2 (steady-state medians; ≈ within a factor 1.5)",
                all(max(k3[k], k4[k]) < k2[k] and max(k3[k], k4[k]) <= 1.5 * min(k3[k], k4[k])
                    for k in ("steady_F_median", "steady_T_median"))))
if "SP2-ML" in t and best:
    rel.append(("SP2-ML slightly worse than SP-ML / SPK-ML on the torques (steady ε^T)",
                t["SP2-ML"]["steady_T_median"] > min(t[b]["steady_T_median"] for b in best)))
lines = [f"# Thesis §6.5 on the simulated iCub right arm, d = {d} features (generated by bench/ch6_study.sh)", "",
         "Initialisation on the first 1000 XY samples, rls over the other 9000 (stage 1), then 5 XZ subsets of "
         "2000 samples each from θ̂¹ (stage 2); ε_t of (6.61) with T = 25 (one circle), ε^F over the forces, ε^T over "
         "the moments, averaged over the 5 subsets. Steady state: after 30 s of the subset.", "",
         ("Inputs of the features: each divided by its standard deviation over the first 1000 samples "
          "(CH6_SCALE=std, rff scale=); the RBD parts read them raw; NP-ML-unscaled is NP-ML on the raw inputs."
          if os.environ.get("CH6_SCALE", "none") == "std" else
          "Inputs of the features: the raw q, q̇, q̈ (the thesis's; CH6_SCALE=std divides each by its standard "
          "deviation, see docs/results/ch6-scaled)."), "",
         ("Outputs: every model is of y_k/s_k with s_k each output's RMS over the first 1000 samples "
          "(CH6_OUTPUTS=rms, the models' output_scale=[" + ", ".join(open(os.path.join(sys.argv[1], "output_rms")).read().split())
          + "] for fx fy fz mx my mz), so that one σ² weighs forces and moments alike; an RBD part's rows are divided "
          "by the same s_k (π stays the robot's); the per-output variants, whose channels each have their own σ², "
          "run without it."
          if os.environ.get("CH6_OUTPUTS", "raw") == "rms" else
          "Outputs: as measured, N and N·m under one σ² (CH6_OUTPUTS=rms divides each by its RMS, see "
          "docs/results/ch6-outputs-rms)."), "",
         "| model | ε^F steady median [q25, q75] | ε^T steady median [q25, q75] | ε^F first 60 s | ε^T first 60 s | "
         "ε^F stage 1 | ε^T stage 1 | s, run 1 | s, runs 2–5 |", "|---|---|---|---|---|---|---|---|---|"]
for m, r in t.items():
    lines.append(f"| {m} | {r['steady_F_median']:.4f} [{r['steady_F_q25']:.4f}, {r['steady_F_q75']:.4f}] | "
                 f"{r['steady_T_median']:.4f} [{r['steady_T_q25']:.4f}, {r['steady_T_q75']:.4f}] | "
                 f"{r['first60_F_mean']:.4f} | {r['first60_T_mean']:.4f} | {r['stage1_F_median']:.4f} | "
                 f"{r['stage1_T_median']:.4f} | {r['seconds_run1']:.1f} | {r['seconds_later_median']:.1f} |")
lines += ["", "Run 1 of a model tunes η on its first 1000 samples (ml or vs) and runs rls; the five records "
          "share those samples, so runs 2–5 of a shared-output model take run 1's η and σ² through "
          "fixed(...) and only run rls (the per-output variants tune one η per output channel on every run; P, SP, SP2 and SPK have one π for every output). The derivative-free "
          "models (§6.4) read the positions q1..q4 only.", "",
          "Spec strings (one per thesis label; FSF-k2/k4: FSF with k = 2, 4 features, Fig. 6.8):", ""]
lines += [f"- {m}: `{s}`" for m, s in specs.items()]
if failed:
    lines += ["", "Failed runs:", ""] + [f"- {m}: {len(v)} of 5 ({v[0][:200]})" for m, v in failed.items()]
lines += ["", "## The thesis' relations on this run", ""]
lines += [f"- {'holds' if okk else 'does not hold'}: {text}" for text, okk in rel]
open(f"{out}/summary.md", "w").write("\n".join(lines) + "\n")
json.dump({"d": int(d), "models": t, "relations": [{"relation": a, "holds": bool(b)} for a, b in rel]},
          open(f"{out}/summary.json", "w"), indent=2)
print(f"{len(series)} models", file=sys.stderr)
PY
# Fig. 6.4 (ε over time in stage 2) and Fig. 6.5 (steady-state medians and quartiles).
python3 - "$out" <<'PY' > "$work/plot.gp"
import json, sys
out = sys.argv[1]
header = open(f"{out}/epsilon.csv").readline().strip().split(",")
models = [h[:-2] for h in header[1::2]]
print('set terminal svg size 1000,700 font "sans,10"')
print(f'set output "{out}/epsilon.svg"')
print('set datafile separator ","')
print('set logscale y')
print('set key outside right')
print('set xlabel "time in the XZ subset [s]"')
print('set multiplot layout 2,1 title "ε_t (6.61), T = 25, averaged over 5 XZ subsets (thesis Fig. 6.4)"')
for part, col0 in (("forces ε^F", 2), ("moments ε^T", 3)):
    print(f'set ylabel "{part}"')
    print("plot " + ", ".join(f'"{out}/epsilon.csv" using 1:{col0 + 2 * i} with lines title "{m}"' for i, m in enumerate(models)))
print("unset multiplot")
s = json.load(open(f"{out}/summary.json"))["models"]
with open(f"{out}/steady.dat", "w") as fh:
    for i, m in enumerate(s):
        r = s[m]
        fh.write(f'{i} "{m}" {r["steady_F_median"]} {r["steady_F_q25"]} {r["steady_F_q75"]} {r["steady_T_median"]} {r["steady_T_q25"]} {r["steady_T_q75"]}\n')
print('set datafile separator whitespace')
print(f'set output "{out}/steady.svg"')
print('set terminal svg size 900,400 font "sans,10"')
print('unset logscale y')
print('set logscale y')
print('set multiplot layout 1,2 title "steady state (after 30 s): median and quartiles of ε (thesis Fig. 6.5)"')
print('set xtics rotate by -30')
print('set xrange [-0.5:%d]' % len(s))
print('unset key')
for part, c in (("ε^F", 3), ("ε^T", 6)):
    print(f'set ylabel "{part}"')
    print(f'plot "{out}/steady.dat" using 1:{c}:{c + 1}:{c + 2}:xtic(2) with yerrorbars pt 7')
print("unset multiplot")
PY
gnuplot "$work/plot.gp"
rm -f "$out/steady.dat"
echo "$d features" > "$out/FEATURES"
echo "wrote $out" >&2
