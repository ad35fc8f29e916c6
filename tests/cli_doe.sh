#!/usr/bin/env bash
# prestretch doe: output format, reproducibility, augmentation and bad input (exit status,
# message, no output file left behind).
set -u
exe=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1
failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }

vars=(--var an=0.05:0.45 --var bi=0.05:0.45 --var tr=-1:2)

# --- a maximin design: header, row count, bounds, one point per stratum in every column
"$exe" doe --method maximin-lhs --points 20 "${vars[@]}" --seed 3 --iterations 40 --out d.csv --metrics > m.json ||
  fail "maximin-lhs run"
[ "$(head -1 d.csv)" = "an,bi,tr" ] || fail "header is '$(head -1 d.csv)'"
[ "$(tail -n +2 d.csv | wc -l)" -eq 20 ] || fail "expected 20 rows"
awk -F, 'NR > 1 {
  lo[1] = 0.05; hi[1] = 0.45; lo[2] = 0.05; hi[2] = 0.45; lo[3] = -1; hi[3] = 2;
  for (k = 1; k <= 3; ++k) {
    if ($k < lo[k] || $k > hi[k]) { print "out of bounds: " $0; bad = 1 }
    s = int(($k - lo[k]) / (hi[k] - lo[k]) * 20); seen[k, s]++
  }
} END {
  for (k = 1; k <= 3; ++k) for (s = 0; s < 20; ++s) if (seen[k, s] != 1) { print "column " k " stratum " s; bad = 1 }
  exit bad
}' d.csv || fail "maximin-lhs is not a Latin hypercube in physical units"
for key in min_distance phi_p cd2; do
  grep -q "\"$key\":[0-9.e-]*" m.json || fail "--metrics lacks $key: $(cat m.json)"
done

# --- same seed, same file; another seed, another design
"$exe" doe --method maximin-lhs --points 20 "${vars[@]}" --seed 3 --iterations 40 --out d2.csv || fail "rerun"
cmp -s d.csv d2.csv || fail "same seed gave a different design"
"$exe" doe --method maximin-lhs --points 20 "${vars[@]}" --seed 4 --iterations 40 --out d3.csv || fail "seed 4"
cmp -s d.csv d3.csv && fail "different seeds gave the same design"

# --- other methods
"$exe" doe --method sobol --points 16 "${vars[@]}" --out s.csv || fail "sobol"
[ "$(tail -n +2 s.csv | wc -l)" -eq 16 ] || fail "sobol row count"
"$exe" doe --method halton --points 10 "${vars[@]}" --out h.csv || fail "halton"
"$exe" doe --method lhs --points 10 "${vars[@]}" --out l.csv || fail "lhs"
"$exe" doe --method full-factorial --levels 3 --var a=0:1 --var b=10:20 --out f.csv || fail "full-factorial"
[ "$(tail -n +2 f.csv | sort -u | wc -l)" -eq 9 ] || fail "full factorial 3x3 must have 9 distinct rows"
grep -qx "0,10" f.csv && grep -qx "1,20" f.csv && grep -qx "0.5,15" f.csv || fail "factorial levels at ends and centre"

# --- augmentation keeps the given points first (same values), then adds new ones
printf 'bi,an,tr\n0.1,0.2,0\n# a comment\n0.3,0.4,1.5\n' > old.csv
"$exe" doe --points 8 "${vars[@]}" --augment old.csv --iterations 20 --out a.csv || fail "augment"
[ "$(tail -n +2 a.csv | wc -l)" -eq 10 ] || fail "augment must give 2 + 8 rows"
awk -F, 'NR == 2 && !($1 == 0.2 && $2 == 0.1 && $3 == 0) { exit 1 }
         NR == 3 && !($1 == 0.4 && $2 == 0.3 && $3 == 1.5) { exit 1 }' a.csv || fail "augment changed the given points: $(head -3 a.csv)"

# --- bad input: non-zero exit, a message naming the problem, no output file
expect_error() {  # expect_error "message part" args...
  local want=$1
  shift
  rm -f out.csv
  local err
  err=$("$exe" doe "$@" --out out.csv 2>&1 >/dev/null)
  local status=$?
  [ $status -ne 0 ] || fail "exit 0 for: $*"
  grep -qF -- "$want" <<< "$err" || fail "message for '$*' lacks '$want': $err"
  [ ! -e out.csv ] || fail "output file left behind for: $*"
  ls out.csv.tmp* > /dev/null 2>&1 && fail "temporary file left behind for: $*"
}
expect_error "unknown DOE method 'maximin'" --method maximin --points 5 "${vars[@]}"
expect_error "valid: maximin-lhs, lhs, sobol, halton, full-factorial" --method foo --points 5 "${vars[@]}"
expect_error "--points must be at least 1" --points 0 "${vars[@]}"
expect_error "--points must be at least 1" --points -3 "${vars[@]}"
expect_error "--points is required" "${vars[@]}"
expect_error "lower bound" --points 5 --var a=0.5:0.5
expect_error "lower bound" --points 5 --var a=2:1
expect_error "expected name=lower:upper" --points 5 --var a=1
expect_error "given twice" --points 5 --var a=0:1 --var a=0:2
expect_error "needs points = L^2" --method full-factorial --points 10 --var a=0:1 --var b=0:1
printf 'an,bi\n0.1,0.2\n' > wrong.csv
expect_error "wrong.csv: columns (an, bi) do not match the --var names (an, bi, tr)" --points 5 "${vars[@]}" --augment wrong.csv
printf 'an,bi,tr\n0.1,0.2,0\n\n0.3,0.9,1\n' > outside.csv
expect_error "outside.csv:4: bi = 0.90000000000000002 is outside the bounds" --points 5 "${vars[@]}" --augment outside.csv
printf 'an,bi,tr\n0.1,x,0\n' > malformed.csv
expect_error "malformed.csv:2" --points 5 "${vars[@]}" --augment malformed.csv
expect_error "missing.csv" --points 5 "${vars[@]}" --augment missing.csv
expect_error "cannot augment" --method sobol --points 5 "${vars[@]}" --augment old.csv

# an existing output file is not touched by a failing run
echo keep > out.csv
"$exe" doe --method foo --points 5 "${vars[@]}" --out out.csv 2> /dev/null && fail "bad method accepted"
[ "$(cat out.csv)" = keep ] || fail "failing run modified an existing output file"

# --- help documents the flags
help=$("$exe" doe --help) || fail "--help exit status"
for flag in --method --points --var --seed --out --augment --metrics --time-limit --levels; do
  grep -q -- "$flag" <<< "$help" || fail "--help does not mention $flag"
done

[ $failures -eq 0 ] && echo "cli_doe: all checks passed"
exit $failures
