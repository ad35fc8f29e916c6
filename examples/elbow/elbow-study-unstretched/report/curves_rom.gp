set terminal pngcairo size 720,480
set output 'curves_rom.png'
set datafile separator ','
set datafile columnheaders
set grid
set key outside right
set title 'surrogate rom along each variable through the optimum'
set xlabel 'variable scaled to its bounds [0, 1]'
set ylabel 'rom'
plot for [i=2:6] 'curves_rom.csv' using 1:i with lines lw 2 title columnhead(i)
