set terminal pngcairo size 640,560
set output 'fe_vs_surrogate_rom.png'
set datafile separator ','
set datafile columnheaders
set size ratio -1
set grid
set title 'backend vs surrogate (leave-one-out): rom'
set xlabel 'backend rom'
set ylabel 'surrogate rom (LOO)'
set key top left
plot 'fe_vs_surrogate_rom.csv' using 2:4 with points pt 7 ps 0.8 title 'design points', x with lines lw 2 title '1:1'
