set terminal pngcairo size 720,480
set output 'steps.png'
set datafile separator ','
set datafile columnheaders
set grid
set title 'elbow angle per load step at the optimum (point 154)'
set ylabel 'theta (deg)'
set xtics rotate by -30
plot 'steps.csv' using 1:3:xtic(2) with linespoints lw 2 pt 7 notitle
