set terminal svg size 640,400
set output 'ir_error.svg'
set style data boxplot
set style fill solid 0.3
unset key
set ylabel 'IR error (eq. 5.41)'
set xtics ('EB' 1, 'LMI' 2, 'MLPF' 3, 'MCMC-mean' 4, 'MCMC-MAP' 5)
plot 'ir_error.dat' using (1):1, 'ir_error.dat' using (2):2, 'ir_error.dat' using (3):3, 'ir_error.dat' using (4):4, 'ir_error.dat' using (5):5
