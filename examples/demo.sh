#!/usr/bin/env bash
# ./run demo: identify one system of a random data bank (thesis §3.5, data set D4:
# a 30th-order system, poles inside |z| < 0.95, band-limited input, SNR = 1, N = 500)
# by least squares and by Empirical Bayes with the TC and DC kernels, and compare the
# impulse-response fits against the true impulse response.
set -euo pipefail
bayesid="$1"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
data="$here/data/bank-d4.csv"
truth="$here/data/bank-d4.truth.csv"

echo "bayesid demo — data: $(cat "$here/data/bank-d4.spec.txt") (record 1)"
echo
for spec in "fir(n=100) | ls" "fir(n=100, kernel=tc) | ml | eb" "fir(n=100, kernel=dc) | ml | eb"; do
  echo "\$ bayesid fit --spec \"$spec\" --data examples/data/bank-d4.csv --truth examples/data/bank-d4.truth.csv --format summary"
  "$bayesid" fit --spec "$spec" --data "$data" --truth "$truth" --format summary
  echo
done
echo "Least squares over-fits 100 coefficients from 500 noisy samples; the Bayesian prior"
echo "(hyperparameters tuned by maximum marginal likelihood) recovers the impulse response."
echo "Next: 'bayesid plugins' lists every component; 'bayesid help fit' the options; README.md."
