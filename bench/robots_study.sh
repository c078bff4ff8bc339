#!/usr/bin/env bash
# Thesis ch. 6 estimators on real robots (issue 12), generated (never typed) into
# docs/results/robots/:
#   SARCOS (batch)   the standard IAS split (13922 training, 5569 test rows; about half of the
#                    test rows also occur in the training rows): NP-ML `rff(d=D) | ml | eb` and NP-VS
#                    on the training rows, the normalised MSE per joint on the test rows
#                    (nMSE = MSE/var). No description of the SARCOS arm is bundled, so the models
#                    with an RBD part do not apply.
#   Panda (online)   the measured trajectory (1 kHz, 21 s) taken every 10th sample (100 Hz):
#                    η on the first 600 samples, rls over the rest, ε_t (6.61) with T = 25 (0.25 s)
#                    averaged over the 7 torques.
#   UR10 (online)    the 2000 tuning samples (urPicknPlaceHyper) then the pick-and-place record
#                    (12349): η on the tuning samples, rls over everything, ε_t over the
#                    pick-and-place part.
# On the Panda and the UR10 every estimator of §6.3.2 and §6.4 that applies: P, NP-ML, NP-VS,
# SP-ML, SP2-ML, SP2-VS, SPK-ML on x = [q, q̇, q̈] (q̈ differentiated; the RBD parts with the bundled
# robots franka-panda and ur10, joint torques: sensor='none') and the derivative-free NP-ML-FVA and
# NP-ML-FSF on q alone, on the measured signals in their units (the thesis's convention: one σ² for
# the joint torques in N·m), the features' inputs divided by their standard deviations over the
# tuning part (rff's scale=; one τ serves every input, the RBD parts read the raw signals). Beside
# them NP-ML, NP-ML-FVA and NP-ML-FSF once more on records standardised with the tuning part's
# statistics (inputs z-scored, outputs divided by their RMS: one σ² that weighs every joint alike;
# ε_t and nMSE are invariant to a per-output scale of the record, not to how one σ² weighs them).
# SARCOS's records are standardised that way.
#
#   bench/robots_study.sh [BAYESID] [D] [JOBS]    (default: build/bin/bayesid, 200 features, 2)
#   ROBOTS_WORK=DIR keeps the runs in DIR (a rerun does only the missing ones).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cli="${1:-$root/build/bin/bayesid}"
d="${2:-200}"
jobs="${3:-2}"
data="${BAYESID_SHARED_DATA:-$root/../shared/data}/robots"
out="${ROBOTS_OUT:-$root/docs/results/robots}"
for f in sarcos_ias.mat ur10_picknplace.mat panda/positions.txt; do
  [ -f "$data/$f" ] || { echo "robots_study: $data/$f is missing (the measured robot data)" >&2; exit 1; }
done
# ROBOTS_WORK=DIR keeps the runs in DIR: a rerun does only the missing ones.
if [ -n "${ROBOTS_WORK:-}" ]; then
  work="$ROBOTS_WORK"
  mkdir -p "$work"
else
  work="$(mktemp -d)"
  trap 'rm -rf "$work"' EXIT
fi
[ -f "$work/sarcos-train/001.csv" ] || "$cli" simulate --spec "mat(file='$data/sarcos_ias.mat', inputs='X_train', outputs='Y_train')" --out "$work/sarcos-train" >/dev/null
[ -f "$work/sarcos-test/001.csv" ] || "$cli" simulate --spec "mat(file='$data/sarcos_ias.mat', inputs='X_test', outputs='Y_test')" --out "$work/sarcos-test" >/dev/null
[ -f "$work/ur10-hyper/001.csv" ] || "$cli" simulate --spec "mat(file='$data/ur10_picknplace.mat', inputs='urPicknPlaceHyper[1:18]', outputs='urPicknPlaceHyper[19:24]')" --out "$work/ur10-hyper" >/dev/null
[ -f "$work/ur10-main/001.csv" ] || "$cli" simulate --spec "mat(file='$data/ur10_picknplace.mat', inputs='urPicknPlace[1:18]', outputs='urPicknPlace[19:24]')" --out "$work/ur10-main" >/dev/null
[ -f "$work/panda/001.csv" ] || "$cli" simulate --spec "panda(folder='$data/panda')" --out "$work/panda" >/dev/null
# The records, standardised (see the top); column names q1.., dq1.., ddq1.., tau1.. throughout.
python3 - "$work" <<'PY'
import csv, math, sys
work = sys.argv[1]
def read(path):
    rows = list(csv.reader(open(path)))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]
def stats(rows, cols):
    n = len(rows)
    mean = [sum(r[c] for r in rows) / n for c in cols]
    std = [math.sqrt(sum((r[c] - m) ** 2 for r in rows) / n) or 1.0 for c, m in zip(cols, mean)]
    rms = [math.sqrt(sum(r[c] ** 2 for r in rows) / n) or 1.0 for c in cols]
    return mean, std, rms
def write(path, names, rows, nin, ref):
    ins, outs = list(range(nin)), list(range(nin, len(names)))
    mean, std, _ = stats(ref, ins)
    _, _, rms = stats(ref, outs)
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for r in rows:
            f.write(",".join([f"{(r[c] - m) / s:.17g}" for c, m, s in zip(ins, mean, std)] +
                             [f"{r[c] / s:.17g}" for c, s in zip(outs, rms)]) + "\n")
def names(n, outs):
    return [f"q{j}" for j in range(1, n + 1)] + [f"dq{j}" for j in range(1, n + 1)] + \
           [f"ddq{j}" for j in range(1, n + 1)] + [f"tau{j}" for j in range(1, outs + 1)]
_, train = read(f"{work}/sarcos-train/001.csv")
_, test = read(f"{work}/sarcos-test/001.csv")
write(f"{work}/sarcos-train.csv", names(7, 7), train, 21, train)
write(f"{work}/sarcos-test.csv", names(7, 7), test, 21, train)
_, hyper = read(f"{work}/ur10-hyper/001.csv")
_, main = read(f"{work}/ur10-main/001.csv")
_, panda = read(f"{work}/panda/001.csv")
panda = panda[::10]
# The same records in their units, and rff's scale= of the tuning part (all inputs; positions).
def write_raw(path, names, rows, nin, ref):
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for r in rows:
            f.write(",".join(f"{x:.17g}" for x in r) + "\n")
    _, std, _ = stats(ref, list(range(nin)))
    _, _, rms = stats(ref, list(range(nin, len(names))))
    dof = nin // 3
    with open(path + ".scales", "w") as f:
        f.write("scale=[" + ", ".join(f"{x:.6g}" for x in std) + "]\n")
        f.write("scale=[" + ", ".join(f"{x:.6g}" for x in std[:dof]) + "]\n")
        f.write("output_scale=[" + ", ".join(f"{x:.6g}" for x in rms) + "]\n")
write_raw(f"{work}/ur10-raw.csv", names(6, 6), hyper + main, 18, hyper)
write_raw(f"{work}/panda-raw.csv", names(7, 7), panda, 21, panda[:600])
open(f"{work}/sizes", "w").write(f"{len(train)} {len(test)} {len(hyper)} {len(main)} {len(panda)}\n")
PY
read -r n_train n_test n_hyper n_main n_panda < "$work/sizes"
all7="q1,q2,q3,q4,q5,q6,q7,dq1,dq2,dq3,dq4,dq5,dq6,dq7,ddq1,ddq2,ddq3,ddq4,ddq5,ddq6,ddq7"
q7="q1,q2,q3,q4,q5,q6,q7"
all6="q1,q2,q3,q4,q5,q6,dq1,dq2,dq3,dq4,dq5,dq6,ddq1,ddq2,ddq3,ddq4,ddq5,ddq6"
q6="q1,q2,q3,q4,q5,q6"
tau7="tau1,tau2,tau3,tau4,tau5,tau6,tau7"
tau6="tau1,tau2,tau3,tau4,tau5,tau6"
{ read -r panda_x; read -r panda_q; read -r panda_y; } < "$work/panda-raw.csv.scales"
{ read -r ur10_x; read -r ur10_q; read -r ur10_y; } < "$work/ur10-raw.csv.scales"
# SP-ML's and SPK-ML's π (about 40–50 base parameters) is among ml's hyperparameters: room for more
# than Ceres's default 200 iterations.
many="optimizer=ceres(max_iterations=1000)"
# name, record, inputs, outputs, extra fit options ('-': none), spec
{
  printf '%s\t%s\t%s\t%s\t%s\t%s\n' \
    "SARCOS NP-ML" sarcos-train.csv "$all7" "$tau7" "--validate $work/sarcos-test.csv" "rff(d=$d, tau=3) | ml | eb" \
    "SARCOS NP-VS" sarcos-train.csv "$all7" "$tau7" "--validate $work/sarcos-test.csv" "rff(d=$d, tau=3) | vs | eb"
  # robot label, bundled robot, record, tuning samples, x scales, q scales, output_scale of the
  # torques, all inputs, positions, outputs, FVA/FSF filter options. Every model twice: the torques
  # as measured, and (label-RMS) the model of y_k/s_k with s_k each torque's RMS on the tuning part.
  while IFS='|' read -r R robot raw n xs qs ys x q y fd; do
    rb="robot='$robot', sensor='none'"
    while IFS='|' read -r label inputs spec; do
      printf '%s\t%s\t%s\t%s\t-\t%s\n' "$R $label" "$raw" "$inputs" "$y" "$spec" \
        "$R $label-RMS" "$raw" "$inputs" "$y" "$(echo "$spec" | sed -E "s/^(rbd|rff)\(/&$ys, /")"
    done <<EOM
P|$x|rbd($rb) | ml(samples=$n) | rls(horizon=25)
NP-ML|$x|rff(d=$d, $xs, tau=3) | ml(samples=$n) | rls(horizon=25)
NP-VS|$x|rff(d=$d, $xs, tau=3) | vs(samples=$n) | rls(horizon=25)
SP-ML|$x|rff(d=$d, $xs, tau=3, rbd=mean, $rb) | ml(samples=$n, $many) | rls(horizon=25)
SP2-ML|$x|rff(d=$d, $xs, tau=3, rbd=ls, $rb) | ml(samples=$n) | rls(horizon=25, mean_samples=$n)
SP2-VS|$x|rff(d=$d, $xs, tau=3, rbd=ls, $rb) | vs(samples=$n) | rls(horizon=25, mean_samples=$n)
SPK-ML|$x|rff(d=$d, $xs, tau=3, rbd=kernel, $rb) | ml(samples=$n, $many) | rls(horizon=25)
NP-ML-FVA|$q|rff(d=$d, $qs, tau=3, locations=fva, $fd) | ml(samples=$n) | rls(horizon=25)
NP-ML-FSF|$q|rff(d=$d, $qs, tau=3, locations=fsf, features=3, $fd) | ml(samples=$n) | rls(horizon=25)
EOM
  done <<EOS
Panda|franka-panda|panda-raw.csv|600|$panda_x|$panda_q|$panda_y|$all7|$q7|$tau7|lags=10, ts=0.01
UR10|ur10|ur10-raw.csv|$n_hyper|$ur10_x|$ur10_q|$ur10_y|$all6|$q6|$tau6|lags=10
EOS
} > "$work/jobs"
export cli work
run_one() {
  IFS=$'\t' read -r name record inputs outputs extra spec <<< "$1"
  local file start end
  file="$work/$(echo "$name" | tr ' ' '_')"
  [ -f "$file.json" ] && [ -f "$file.seconds" ] && return 0  # ROBOTS_WORK: done before
  rm -f "$file.failed"
  [ "$extra" = "-" ] && extra=""
  start=$(date +%s.%N)
  # shellcheck disable=SC2086
  nice -n 10 "$cli" fit --spec "$spec" --data "$work/$record" --input "$inputs" --output "$outputs" $extra \
    --out "$file.json" 2>"$file.err" || echo failed > "$file.failed"
  end=$(date +%s.%N)
  awk -v a="$start" -v b="$end" 'BEGIN { printf "%.3f\n", b - a }' > "$file.seconds"
}
export -f run_one
tr '\n' '\0' < "$work/jobs" | xargs -0 -P "$jobs" -I{} bash -c 'run_one "$1"' _ {}
mkdir -p "$out"
python3 - "$work" "$out" "$d" "$n_hyper" <<'PY'
import json, os, statistics, sys
work, out, d, n_hyper = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
jobs = [l.split("\t") for l in open(f"{work}/jobs").read().splitlines()]
res, secs, failed = {}, {}, {}
for name, *_, spec in jobs:
    f = f"{work}/{name.replace(' ', '_')}"
    secs[name] = float(open(f + ".seconds").read())
    if os.path.exists(f + ".failed"):
        failed[name] = open(f + ".err").read().strip()[:300]
        continue
    res[name] = json.load(open(f + ".json"))
specs = {name: spec for name, *_, spec in jobs}
# Published figures beside ours (cited, not measured here): SARCOS joint 1, GPML split.
PUBLISHED_SMSE_JOINT1 = {"linear regression": 0.075, "GP regression": 0.011}
lines = [f"# Chapter 6 estimators on real robots, d = {d} features (generated by bench/robots_study.sh)", ""]
summary = {"d": d}
# SARCOS: nMSE per joint = (1 − fit/100)² of the validation's NRMSE fit (MSE over the variance).
sarcos = {label: res[f"SARCOS {label}"] for label in ("NP-ML", "NP-VS") if f"SARCOS {label}" in res}
if sarcos:
    lines += ["## SARCOS (IAS split: 13922 training rows, 5569 test rows)", "",
              "NP-ML and NP-VS trained on the training rows (η by ml, or by vs's grid on a 70/30 split of "
              "them), scored on the test rows. About half of the test rows also occur among the training "
              "rows, which flatters every method on this split. No description of the SARCOS arm is "
              "bundled, so P, SP, SP2 and SPK do not apply.", "",
              "| joint | " + " | ".join(str(j) for j in range(1, 8)) + " | mean | s | τ̂ |",
              "|---|" + "---|" * 10]
    for label, r in sarcos.items():
        nmse = [(1 - o["validation"]["prediction_fit"] / 100) ** 2 for o in r["outputs"]]
        s_ = secs[f"SARCOS {label}"]
        tau = r["outputs"][0]["hyperparameters"]["tau"]
        summary.setdefault("sarcos", {})[label] = {"nmse": nmse, "mean_nmse": statistics.fmean(nmse), "seconds": s_,
                                                   "hyperparameters": r["outputs"][0]["hyperparameters"]}
        lines.append(f"| nMSE, {label} | " + " | ".join(f"{x:.4f}" for x in nmse) +
                     f" | {statistics.fmean(nmse):.4f} | {s_:.0f} | {tau:.3g} |")
    summary["sarcos"]["published_smse_joint1_gpml_split"] = PUBLISHED_SMSE_JOINT1
    summary["sarcos"]["published_source"] = "Rasmussen & Williams 2006, GPML, §2.5 p. 24"
    lines += ["", "τ̂ in standardised inputs. Published, for orientation only (another split, so not the same "
              "test): Rasmussen & Williams, "
              "*Gaussian Processes for Machine Learning* (MIT Press, 2006), §2.5, p. 24, on the GPML split of "
              "SARCOS (44 484 training, 4 449 test rows; inputs standardised, outputs centred on the training "
              "set), the torque of joint 1 only: standardised MSE (MSE over the training variance) "
              f"{PUBLISHED_SMSE_JOINT1['linear regression']} for linear regression and "
              f"{PUBLISHED_SMSE_JOINT1['GP regression']} for full GP regression (NP-ML's and NP-VS's joint 1 "
              "above: MSE over the test variance, on the IAS split whose test rows half recur in training).", ""]
def eps(r):
    e = r["diagnostics"]["rls"]["epsilon"]
    return [statistics.fmean(row) for row in e]
BASE = (("P", "q, q̇, q̈"), ("NP-ML", "q, q̇, q̈"), ("NP-VS", "q, q̇, q̈"), ("SP-ML", "q, q̇, q̈"), ("SP2-ML", "q, q̇, q̈"),
        ("SP2-VS", "q, q̇, q̈"), ("SPK-ML", "q, q̇, q̈"), ("NP-ML-FVA", "q"), ("NP-ML-FSF", "q"))
LABELS = tuple((l, i, "as measured") for l, i in BASE) + tuple((l + "-RMS", i, "÷ RMS") for l, i in BASE)
for robot, start, note in (("Panda", 600, "100 Hz (every 10th sample of the 1 kHz record), η on the first 600 samples "
                                           "(6 s), ε over the remaining samples"),
                           ("UR10", n_hyper, f"η on the {n_hyper} tuning samples, ε over the pick-and-place samples")):
    rows = []
    for label, inputs, outputs in LABELS:
        name = f"{robot} {label}"
        if name not in res:
            continue
        e = eps(res[name])[start - 1:]
        tenth = len(e) // 10
        q = statistics.quantiles(e, n=4)
        rows.append((label, inputs, outputs, statistics.median(e), q[0], q[2], statistics.median(e[:tenth]),
                     statistics.fmean(e), secs[name]))
        summary.setdefault(robot.lower(), {})[label] = {
            "median": rows[-1][3], "q25": rows[-1][4], "q75": rows[-1][5], "first_tenth_median": rows[-1][6],
            "mean": rows[-1][7], "seconds": rows[-1][8]}
    lines += [f"## {robot} (online: rls with ε_t of (6.61), T = 25, the mean over the joints)", "", note + ".", "",
              "| model | inputs | torques | ε median [q25, q75] | ε median, first tenth | ε mean | s |",
              "|---|---|---|---|---|---|---|"]
    for label, inputs, outputs, med, q25, q75, first, mean, s_ in rows:
        lines.append(f"| {label.removesuffix('-RMS')} | {inputs} | {outputs} | {med:.4f} [{q25:.4f}, {q75:.4f}] | "
                     f"{first:.4f} | {mean:.4f} | {s_:.1f} |")
    lines += ["", "The record in its units throughout; the features' inputs divided by their standard deviations "
              "over the tuning samples (rff's scale=), the RBD parts (P, SP, SP2, SPK) on the raw signals with the "
              "bundled robot. Torques as measured: one σ² for every joint torque in N·m (the thesis's convention). "
              "÷ RMS: the same spec with output_scale=[s_k], s_k each torque's RMS over the tuning samples — the "
              "model of τ_k/s_k, so that one σ² weighs every joint alike (an RBD part's rows divided by s_k, π "
              "stays the robot's). ε_t divides by the horizon's Σy² of each joint (the same in either unit), so a "
              "horizon where a joint's torque passes near zero gives a large value: the median and quartiles are "
              "the robust summary, the mean is shown for completeness.", ""]
lines += ["Spec strings:", ""] + [f"- {n}: `{s}`" for n, s in specs.items()]
if failed:
    lines += ["", "Failed runs:", ""] + [f"- {n}: {e}" for n, e in failed.items()]
open(f"{out}/summary.md", "w").write("\n".join(lines) + "\n")
json.dump(summary, open(f"{out}/summary.json", "w"), indent=2)
print(f"wrote {out}/summary.md", file=sys.stderr)
PY
