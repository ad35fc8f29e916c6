#!/usr/bin/env bash
# The main job, shortened: the elbow calibration study on the line-of-action elbow must verify its
# optimum (F_FM below 1 % of r̃) and fit r with a leave-one-out R² above 0.9.
set -euo pipefail
exe=$1; root=$2
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
sed -e 's/^points = 150/points = 80/' -e 's/^samples = 4096/samples = 1024/' -e 's/^bootstrap = 200/bootstrap = 20/' \
  "$root/examples/elbow/study.toml" > "$work/study.toml"
"$exe" study run "$work/study.toml" --jobs 2 --quiet
report="$work/elbow-study/report"
verified=$(awk -F, 'NR>1 {v=$6} END {print v}' "$report/verification.csv")
f_fm=$(awk -F, 'NR>1 {v=$5} END {print v}' "$report/verification.csv")
loo_r2=$(awk -F, '$1=="r" {print $8}' "$report/accuracy.csv")
echo "verified=$verified F_FM=$f_fm loo_r2(r)=$loo_r2"
[ "$verified" = "1" ] || { echo "optimum not verified"; exit 1; }
awk -v f="$f_fm" 'BEGIN {exit !(f < 0.00519)}' || { echo "F_FM too large"; exit 1; }
awk -v r="$loo_r2" 'BEGIN {exit !(r > 0.9)}' || { echo "LOO R2 of r too low"; exit 1; }
"$exe" study status "$work/elbow-study" > /dev/null
