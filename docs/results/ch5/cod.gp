set terminal svg size 640,400
set output 'cod.svg'
set style data boxplot
set style fill solid 0.3
unset key
set ylabel 'COD (%)'
set xtics ('true' 1, 'EB' 2, 'LMI' 3, 'MLPF' 4, 'MCMC-mean' 5, 'MCMC-MAP' 6)
plot 'cod.dat' using (1):1, 'cod.dat' using (2):2, 'cod.dat' using (3):3, 'cod.dat' using (4):4, 'cod.dat' using (5):5, 'cod.dat' using (6):6
