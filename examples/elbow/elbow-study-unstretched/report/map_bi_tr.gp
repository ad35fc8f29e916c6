set terminal pngcairo size 640,560
set output 'map_bi_tr.png'
set datafile separator ','
set datafile columnheaders
set view map
set size ratio -1
set title 'objective F (eq. 13) over bi, tr (others at the optimum)'
set xlabel 'bi'
set ylabel 'tr'
splot 'map_bi_tr.csv' using 1:2:3 with pm3d notitle, '-' using 1:2:(0) with points pt 7 ps 1.5 lc rgb 'white' title 'optimum'
x,y
0.30554432406429899,0.23950602708795804
e
