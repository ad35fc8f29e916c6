#!/usr/bin/env bash
# prestretch fit / predict end to end: fit y = sin(2a) + b^2 from 40 points, predict with gradients,
# compare with the closed form; bad input gives a non-zero exit and a message naming the file.
set -u
prestretch=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

# expect_error "fragment" cmd...: non-zero exit and stderr containing the fragment.
expect_error() {
  local fragment=$1; shift
  if "$@" > out.txt 2> err.txt; then
    fail "no error from: $*"
  elif ! grep -qF -- "$fragment" err.txt; then
    fail "message of '$*' does not contain '$fragment': $(cat err.txt)"
  fi
}

# Samples on a Kronecker (golden-ratio) sequence: deterministic, distinct, space filling.
awk 'BEGIN { print "a,b,noise,y";
  for (i = 1; i <= 40; i++) { a = 2 * ((i * 0.6180339887498949) % 1); b = (i * 0.7548776662466927) % 1;
    printf "%.17g,%.17g,%.17g,%.17g\n", a, b, (i * 0.5698402909980532) % 1, sin(2 * a) + b * b } }' > samples.csv

"$prestretch" fit samples.csv --response y --inputs a,b --out model.json > report.json 2> err.txt \
  || fail "fit failed: $(cat err.txt)"
for key in r2 rms rms_rel loo_rms loo_r2 max_abs_error n_points shape; do
  grep -q "\"$key\":" report.json || fail "report has no key $key"
done
grep -q '"n_points": 40' report.json || fail "n_points is not 40"
[ -s model.json ] || fail "no model file"
loo_r2=$(grep '"loo_r2":' report.json | sed 's/.*: *//; s/,//')
awk -v v="$loo_r2" 'BEGIN { exit !(v > 0.99 && v <= 1) }' || fail "loo_r2 $loo_r2 not in (0.99, 1]"

# Predict at new points (columns in another order, one extra column) and at a training point.
awk 'BEGIN { print "extra,b,a";
  for (i = 1; i <= 25; i++) printf "%d,%.17g,%.17g\n", i, 0.1 + 0.8 * ((i * 0.31) % 1), 0.2 + 1.6 * ((i * 0.47) % 1) }' > points.csv
"$prestretch" predict model.json points.csv --gradient --out pred.csv 2> err.txt || fail "predict failed: $(cat err.txt)"
[ "$(head -1 pred.csv)" = "a,b,y,dy/da,dy/db" ] || fail "header of pred.csv: $(head -1 pred.csv)"
[ "$(wc -l < pred.csv)" -eq 26 ] || fail "pred.csv has $(wc -l < pred.csv) lines, expected 26"
awk -F, 'NR > 1 { e = $3 - (sin(2 * $1) + $2 * $2); ga = $4 - 2 * cos(2 * $1); gb = $5 - 2 * $2;
  if (e < 0) e = -e; if (ga < 0) ga = -ga; if (gb < 0) gb = -gb;
  if (e > 0.02 || ga > 0.15 || gb > 0.15) { print "line " NR ": error " e ", gradient errors " ga ", " gb; bad = 1 } }
  END { exit bad }' pred.csv || fail "predictions far from sin(2a) + b^2"
awk -F, 'NR == 2 { print "a,b"; print $1 "," $2 }' samples.csv > train.csv
"$prestretch" predict model.json train.csv --out train_pred.csv 2> err.txt || fail "predict at a training point failed"
expected=$(awk -F, 'NR == 2 { print $4 }' samples.csv)
got=$(awk -F, 'NR == 2 { print $3 }' train_pred.csv)
awk -v e="$expected" -v g="$got" 'BEGIN { d = e - g; if (d < 0) d = -d; exit !(d < 1e-9) }' \
  || fail "no interpolation at a training point: $got vs $expected"

# Options: default inputs (all but the response), bounds, anisotropic scales, smoothing.
"$prestretch" fit samples.csv --response y --bounds a=0:2 b=0:1 noise=0:1 --anisotropic --smoothing auto \
  --out model2.json > report2.json 2> err.txt || fail "fit with options failed: $(cat err.txt)"
grep -q '"noise"' model2.json || fail "default inputs do not include 'noise'"
grep -q '"upper": 2.0' model2.json || fail "--bounds a=0:2 not recorded"
"$prestretch" fit samples.csv --response y --inputs a,b --smoothing 1e-6 --shape 0.5 --out model3.json > report3.json \
  || fail "fit with fixed smoothing and shape failed"
grep -q '"shape": 0.5' report3.json || fail "--shape 0.5 not used"

# Bad input: non-zero exit, a message naming the file (or flag), no output file left behind.
expect_error "missing.csv" "$prestretch" fit missing.csv --response y --out bad.json
printf 'a,b,y\n0,0,1\n1,0.5,x\n' > malformed.csv
expect_error "malformed.csv:3" "$prestretch" fit malformed.csv --response y --out bad.json
expect_error "no column 'z'" "$prestretch" fit samples.csv --response z --out bad.json
expect_error "no column 'c'" "$prestretch" fit samples.csv --response y --inputs a,c --out bad.json
{ head -5 samples.csv; sed -n 3p samples.csv; tail -n +6 samples.csv; } > dup.csv
expect_error "dup.csv: lines 3 and 6" "$prestretch" fit dup.csv --response y --out bad.json
head -4 samples.csv > few.csv
expect_error "too few" "$prestretch" fit few.csv --response y --out bad.json
expect_error "--smoothing 'lots'" "$prestretch" fit samples.csv --response y --smoothing lots --out bad.json
expect_error "'q' is not an input" "$prestretch" fit samples.csv --response y --bounds q=0:1 --out bad.json
[ -e bad.json ] && fail "a failed fit left bad.json behind"
printf 'a\n0.5\n' > onecol.csv
expect_error "missing input column b" "$prestretch" predict model.json onecol.csv --out badpred.csv
echo '{"format": "prestretch-rbf", "version": 1}' > broken.json
expect_error "broken.json" "$prestretch" predict broken.json points.csv --out badpred.csv
expect_error "nothere.json" "$prestretch" predict nothere.json points.csv --out badpred.csv
[ -e badpred.csv ] && fail "a failed predict left badpred.csv behind"
"$prestretch" fit --help > help.txt || fail "fit --help"
grep -q -- "--anisotropic" help.txt || fail "fit --help does not document --anisotropic"
"$prestretch" predict --help | grep -q -- "--gradient" || fail "predict --help does not document --gradient"

if [ "$failures" -ne 0 ]; then
  echo "$failures failure(s)"
  exit 1
fi
echo "cli_surrogate: all checks passed"
