set terminal svg size 640,400
set output 'cod.svg'
set style data boxplot
set style fill solid 0.3
unset key
set ylabel 'COD (%)'
set xtics ('EB' 1, 'LMI' 2, 'MLPF' 3, 'MCMC-mean' 4, 'MCMC-MAP' 5)
plot 'cod.dat' using (1):1, 'cod.dat' using (2):2, 'cod.dat' using (3):3, 'cod.dat' using (4):4, 'cod.dat' using (5):5
