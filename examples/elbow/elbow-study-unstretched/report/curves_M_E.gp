set terminal pngcairo size 720,480
set output 'curves_M_E.png'
set datafile separator ','
set datafile columnheaders
set grid
set key outside right
set title 'surrogate M_E along each variable through the optimum'
set xlabel 'variable scaled to its bounds [0, 1]'
set ylabel 'M_E'
plot for [i=2:6] 'curves_M_E.csv' using 1:i with lines lw 2 title columnhead(i)
