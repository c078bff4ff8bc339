#!/usr/bin/env python3
"""Fit the DaISy dryer record (examples/data/dryer.dat) with a TC kernel, tuned by
marginal likelihood, and plot the impulse response with its 95 % band.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/fit_daisy.py [out.png]

The record is real measured data without a true impulse response: the estimate is judged
by its simulation fit on the second half of the record (split=0.5). The plot needs
matplotlib (Debian: python3-matplotlib); without it the script prints the figures only.
"""
import sys
from pathlib import Path

import numpy as np

import bayesid

HERE = Path(__file__).resolve().parent
SPEC = "fir(n=60, kernel=tc) | ml | eb | confidence(alpha=0.95, particles=2000)"


def main(argv):
    data = np.loadtxt(HERE.parent / "data" / "dryer.dat")  # columns u, y; Ts = 0.08 s
    u, y = data[:, 0], data[:, 1]
    r = bayesid.fit(SPEC, u, y, detrend=True, split=0.5)
    g = r["g"]
    band = r["confidence"]
    lower, upper = np.asarray(band["lower"]), np.asarray(band["upper"])
    assert lower.shape == g.shape and np.all(lower <= upper)
    print(f"spec        {r['spec']}")
    print("eta         " + ", ".join(f"{k} = {r['hyperparameters'][k]:.4g}" for k in r["hyperparameter_order"]))
    print(f"sigma2      {r['sigma2']:.4g}")
    print(f"validation  simulation fit {r['validation']['simulation_fit']:.1f} % "
          f"over the last {r['validation']['rows']} samples")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib is not installed: no plot)")
        return 0
    k = np.arange(1, g.size + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.fill_between(k, lower, upper, alpha=0.3, label="95 % band (EB set)")
    ax.plot(k, g, label="ĝ (TC, EB)")
    ax.set_xlabel("lag k")
    ax.set_ylabel("g(k)")
    ax.set_title("DaISy dryer: impulse response")
    ax.legend()
    out = argv[1] if len(argv) > 1 else "dryer-impulse.png"
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
