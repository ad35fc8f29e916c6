#!/usr/bin/env bash
# The Ishigami workflow with the command-line tool only: DOE -> evaluate (awk) -> RBF fit ->
# Sobol on the metamodel and on the analytic function -> SLSQP toward y = 5.
#   examples/ishigami/run.sh [PRESTRETCH_BINARY] [WORK_DIR]
set -euo pipefail
exe=${1:-prestretch}
work=${2:-$(mktemp -d)}
mkdir -p "$work"
pi=3.14159265358979323846
echo "== 1. DOE: 150-point maximin LHS over [-pi, pi]^3"
"$exe" doe --method maximin-lhs --points 150 --var x1=-$pi:$pi --var x2=-$pi:$pi --var x3=-$pi:$pi \
  --seed 1 --out "$work/design.csv"
echo "== 2. evaluate Ishigami (a = 7, b = 0.1) with awk"
awk -F, 'NR==1{print $0 ",y"; next}
         {printf "%s,%.17g\n", $0, sin($1) + 7*sin($2)^2 + 0.1*$3^4*sin($1)}' "$work/design.csv" >"$work/samples.csv"
echo "== 3. RBF fit"
"$exe" fit "$work/samples.csv" --response y --out "$work/model.json"
echo "== 4. Sobol indices on the metamodel, then on the analytic function"
"$exe" sobol --backend model:"$work/model.json" --samples 20480 --bootstrap 200 --out "$work/sobol_model.json"
"$exe" sobol --backend analytic:ishigami --samples 20480 --bootstrap 200 --out "$work/sobol_analytic.json"
echo "== 5. SLSQP toward y = 5 on the metamodel"
"$exe" optimize --backend model:"$work/model.json" --target y=5 --starts 8 --tolerance 0.01 --out "$work/opt.json"
echo "results in $work"
