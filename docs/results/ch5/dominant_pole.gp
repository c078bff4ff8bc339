set terminal svg size 640,400
set output 'dominant_pole.svg'
set style data boxplot
set style fill solid 0.3
unset key
set ylabel 'dominant pole modulus'
set xtics ('EB' 1, 'LMI' 2, 'MLPF' 3, 'MCMC-mean' 4, 'MCMC-MAP' 5)
set arrow from graph 0, first 0.996 to graph 1, first 0.996 nohead dt 2
plot 'dominant_pole.dat' using (1):1, 'dominant_pole.dat' using (2):2, 'dominant_pole.dat' using (3):3, 'dominant_pole.dat' using (4):4, 'dominant_pole.dat' using (5):5
