#!/usr/bin/env bash
# The figure of a simulated XY-circle record (docs/robots.md): q measured vs true, q̇ estimated
# vs true, and the six F/T outputs, over the first 5 s (100 samples at 20 Hz).
#   bench/arm_plot.sh BUILD_DIR OUT.svg
set -euo pipefail
build="$1"; out="$2"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
"$build/bin/bayesid" simulate --spec "arm(samples=100, trajectory=xy)" --out "$tmp/rec" 2>/dev/null
csv="$tmp/rec/001.csv"
gnuplot <<GP
set terminal svg size 900,900 font "sans,10"
set output "$out"
set datafile separator ","
set key autotitle columnhead outside right
set multiplot layout 3,1 title "arm(trajectory=xy): iCub right arm, 10 cm circles, 20 Hz"
set xlabel "sample (20 Hz)"
set ylabel "q (rad)"
plot for [j=1:4] "$csv" using 0:j with points pt 7 ps 0.3 title sprintf("q%d measured", j), \
     for [j=1:4] "$csv" using 0:(column(12+j)) with lines title sprintf("q%d true", j)
set ylabel "dq (rad/s)"
plot for [j=1:4] "$csv" using 0:(column(4+j)) with points pt 7 ps 0.3 title sprintf("dq%d estimated", j), \
     for [j=1:4] "$csv" using 0:(column(16+j)) with lines title sprintf("dq%d true", j)
set ylabel "F (N), M (N m)"
plot for [j=25:30] "$csv" using 0:j with lines
unset multiplot
GP
echo "wrote $out" >&2
