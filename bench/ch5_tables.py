#!/usr/bin/env python3
"""Tables and boxplots of the §5.6 study (bench/ch5_study.sh) from its runs.jsonl.

usage: ch5_tables.py RUNS.jsonl OUT_DIR WALL_SECONDS JOBS

Keeps the records whose EB forward model is unstable (EB's dominant_pole >= 1), then per
method the median / mean / quartiles of cod, dominant_pole and ir_error on those records,
the checks of Figs 5.2-5.4, and gnuplot boxplots (SVG) of the three metrics."""
import json, statistics, subprocess, sys, os

runs_file, out, wall, jobs = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
runs = [json.loads(l) for l in open(runs_file) if l.strip()]
by = {}
for r in runs:
    by.setdefault(r["record"], {})[r["estimator"]] = r
methods = ["LMI", "MLPF", "MCMC-mean", "MCMC-MAP"]
records = sorted(by)
unstable = [k for k in records if by[k].get("EB", {}).get("status") == "ok"
            and by[k]["EB"]["metrics"]["dominant_pole"] >= 1.0]
failed = {m: [k for k in unstable if by[k].get(m, {}).get("status") != "ok"] for m in methods}

def q(v, p):
    v = sorted(v); i = (len(v) - 1) * p; lo = int(i); hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (i - lo)

def stats(v):
    return {"n": len(v), "median": statistics.median(v) if v else None,
            "mean": statistics.fmean(v) if v else None,
            "q25": q(v, 0.25) if v else None, "q75": q(v, 0.75) if v else None}

table = {}
for m in ["EB"] + methods:
    ok = [k for k in unstable if by[k].get(m, {}).get("status") == "ok"]
    table[m] = {}
    for metric in ["cod", "dominant_pole", "ir_error", "ir_error_g", "time"]:
        table[m][metric] = stats([by[k][m]["metrics"][metric] for k in ok if metric in by[k][m]["metrics"]])
# The true model M of (5.39) on the same records: the COD of its own one-step predictor (the
# metric cod_true, scored on the EB run: it does not depend on the estimate), its dominant
# pole (A(z)'s roots are 0.996·e^{±jπ/3} in every record) and an IR error of 0 by definition.
TRUE_POLE = 0.996
true_ok = [k for k in unstable if "cod_true" in by[k]["EB"]["metrics"]]
table["true"] = {"cod": stats([by[k]["EB"]["metrics"]["cod_true"] for k in true_ok]),
                 "dominant_pole": stats([TRUE_POLE] * len(true_ok)),
                 "ir_error": stats([0.0] * len(true_ok)), "ir_error_g": stats([0.0] * len(true_ok)),
                 "time": stats([])}
stable_all = {m: all(by[k][m]["metrics"]["dominant_pole"] < 1.0 for k in unstable if k not in failed[m]) for m in methods}
med = lambda m, x: table[m][x]["median"] if table[m][x]["median"] is not None else float("nan")
checks = {
    "every method stabilises every unstable case": all(stable_all.values()) and not any(failed.values()),
    "dominant poles of the four in [0.996, 1) (median)": all(0.996 <= med(m, "dominant_pole") < 1.0 for m in methods),
    "MCMC-MAP the closest to 0.996 (median |rho - 0.996|)": min(methods, key=lambda m: abs(med(m, "dominant_pole") - 0.996)) == "MCMC-MAP" if unstable else None,
    "MCMC-mean the lowest IR error (median)": min(methods, key=lambda m: med(m, "ir_error")) == "MCMC-mean" if unstable else None,
    "COD of the four within 1 point of each other (median)": (max(med(m, "cod") for m in methods) - min(med(m, "cod") for m in methods)) < 1.0 if unstable else None,
    "COD of the four within 1 point of the true model's (median)": all(abs(med(m, "cod") - med("true", "cod")) < 1.0 for m in methods) if true_ok else None,
    # The same relation record by record: the median over the records of COD_method − COD_true
    # (the medians above are of different records' values, so their difference is not a gap
    # any record has).
    "COD of the four within 1 point of the true model's, paired (median of the differences)": all(
        abs(q([by[k][m]["metrics"]["cod"] - by[k]["EB"]["metrics"]["cod_true"] for k in true_ok if k not in failed[m]], 0.5)) < 1.0
        for m in methods) if true_ok else None,
}
summary_errors = [{"record": r["record"], "estimator": r["estimator"], "error": r.get("error")} for r in runs if r.get("status") != "ok"]
summary = {"records": len(records), "unstable": len(unstable),
           "unstable_fraction": len(unstable) / max(1, len(records)),
           "failed_runs": {m: len(v) for m, v in failed.items()}, "errors": summary_errors,
           "unstable_records": unstable,
           "wall_seconds": wall, "jobs": int(jobs), "per_method": table, "checks": checks}
os.makedirs(out, exist_ok=True)
with open(os.path.join(out, "unstable_runs.jsonl"), "w") as f:  # every run on the unstable records
    for k in unstable:
        for m in ["EB"] + methods:
            if m in by[k]:
                f.write(json.dumps(by[k][m]) + "\n")

json.dump(summary, open(os.path.join(out, "ch5.json"), "w"), indent=2)
with open(os.path.join(out, "ch5.txt"), "w") as f:
    f.write(f"§5.6 study: {len(records)} armax records, {len(unstable)} unstable EB forward models "
            f"({100 * len(unstable) / max(1, len(records)):.2f} %; thesis: about 3 %), wall {wall:.0f} s with {jobs} workers\n\n")
    f.write(f"{'method':<10} {'n':>4} {'COD median':>11} {'rho median':>11} {'IR err median':>14} {'IR err g':>12} {'stage+fit s':>12}\n")
    for m in ["true", "EB"] + methods:
        t = table[m]
        fmt = lambda x, s: ("{:" + s + "}").format(x) if x is not None else "-"
        f.write(f"{m:<10} {t['cod']['n']:>4} {fmt(t['cod']['median'], '11.3f')} {fmt(t['dominant_pole']['median'], '11.5f')} "
                f"{fmt(t['ir_error']['median'], '14.4f')} {fmt(t['ir_error_g']['median'], '12.4f')} {fmt(t['time']['median'], '12.3f')}\n")
    f.write("\n(IR err: eq. 5.41, the mean of the relative errors of g and h; IR err g: the g half alone. true: the\n"
            " generating model M, COD of its own predictor (cod_true), its pole 0.996, IR error 0 by definition)\n")
    f.write("\nchecks (Figs 5.2-5.4):\n")
    for k, v in checks.items():
        f.write(f"  {'yes' if v else ('n/a' if v is None else 'NO ')}  {k}\n")
# Boxplots: one column per method, on the unstable records.
for metric, label in [("cod", "COD (%)"), ("dominant_pole", "dominant pole modulus"), ("ir_error", "IR error (eq. 5.41)")]:
    data_file = os.path.join(out, f"{metric}.dat")
    cols = (["true"] if metric == "cod" and true_ok else []) + ["EB"] + methods
    value = lambda k, m: (by[k]["EB"]["metrics"].get("cod_true", "NaN") if m == "true"
                          else by[k][m]["metrics"][metric] if by[k].get(m, {}).get("status") == "ok" else "NaN")
    with open(data_file, "w") as f:
        for k in unstable:
            f.write(" ".join(str(value(k, m)) for m in cols) + "\n")
    if not unstable:
        continue
    gp = os.path.join(out, f"{metric}.gp")
    with open(gp, "w") as f:
        f.write(f"set terminal svg size 640,400\nset output '{metric}.svg'\nset style data boxplot\n"
                f"set style fill solid 0.3\nunset key\nset ylabel '{label}'\n"
                f"set xtics ({', '.join(repr(m) + ' ' + str(i + 1) for i, m in enumerate(cols))})\n"
                + ("set arrow from graph 0, first 0.996 to graph 1, first 0.996 nohead dt 2\n" if metric == "dominant_pole" else "")
                + "plot " + ", ".join(f"'{metric}.dat' using ({i + 1}):{i + 1}" for i in range(len(cols))) + "\n")
    subprocess.run(["gnuplot", f"{metric}.gp"], cwd=out, check=True)
print(open(os.path.join(out, "ch5.txt")).read())
