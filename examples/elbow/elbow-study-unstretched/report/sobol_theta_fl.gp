set terminal pngcairo size 720,480
set output 'sobol_theta_fl.png'
set datafile separator ','
set datafile columnheaders
set grid ytics
set title 'Sobol indices of theta_fl (95% bootstrap CI)'
set style data histogram
set style histogram errorbars gap 2 lw 1
set style fill solid 0.6 border -1
set yrange [*<0:*]
set ylabel 'index'
plot 'sobol_theta_fl.csv' using 2:3:4:xtic(1) title 'first order S_i', '' using 5:6:7 title 'total T_i'
