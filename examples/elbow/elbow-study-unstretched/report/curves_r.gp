set terminal pngcairo size 720,480
set output 'curves_r.png'
set datafile separator ','
set datafile columnheaders
set grid
set key outside right
set title 'surrogate r along each variable through the optimum'
set xlabel 'variable scaled to its bounds [0, 1]'
set ylabel 'r'
set arrow from graph 0, first 0.51900000000000002 to graph 1, first 0.51900000000000002 nohead dt 2 lc rgb 'black'
plot for [i=2:6] 'curves_r.csv' using 1:i with lines lw 2 title columnhead(i)
