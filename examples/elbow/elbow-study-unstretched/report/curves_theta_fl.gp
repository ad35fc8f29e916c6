set terminal pngcairo size 720,480
set output 'curves_theta_fl.png'
set datafile separator ','
set datafile columnheaders
set grid
set key outside right
set title 'surrogate theta_fl along each variable through the optimum'
set xlabel 'variable scaled to its bounds [0, 1]'
set ylabel 'theta_fl'
plot for [i=2:6] 'curves_theta_fl.csv' using 1:i with lines lw 2 title columnhead(i)
