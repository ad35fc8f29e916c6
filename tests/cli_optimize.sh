#!/usr/bin/env bash
# prestretch optimize: a fitted model (prestretch fit) and an analytic backend; JSON keys and values;
# bad input -> exit != 0, a clear message and no output file.
set -u
exe=${1:?prestretch binary}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
expect_error() {
  local want=$1; shift
  rm -f "$tmp/out.json"
  if "$exe" "$@" >"$tmp/stdout" 2>"$tmp/stderr"; then fail "exit 0 for: $*"; fi
  grep -qF -- "$want" "$tmp/stderr" || { cat "$tmp/stderr"; fail "no '$want' in the message for: $*"; }
  [ ! -e "$tmp/out.json" ] || fail "output file left behind for: $*"
  return 0
}
num() { grep -o "\"$1\": [-0-9.eE+]*" "$2" | head -1 | awk '{print $2}'; }

# 1. Model: y = a + b on a 6 x 6 grid of [0,1]^2 (an RBF with linear tail reproduces it exactly);
#    target y = 1 is the line a + b = 1: F ~ 0, near-optimal correlation ~ -1.
awk 'BEGIN{print "a,b,y"; for(i=0;i<6;i++) for(j=0;j<6;j++){a=i/5; b=j/5; printf "%.17g,%.17g,%.17g\n", a, b, a+b}}' \
  >"$tmp/samples.csv"
"$exe" fit "$tmp/samples.csv" --response y --out "$tmp/model.json" >"$tmp/fit.log" 2>&1 ||
  fail "fit failed: $(cat "$tmp/fit.log")"
"$exe" optimize --backend model:"$tmp/model.json" --target y=1 --starts 4 --seed 2 --out "$tmp/opt.json" \
  >"$tmp/log" 2>&1 || fail "optimize failed: $(cat "$tmp/log")"
for key in best objective optima near_optimal count tolerance ranges correlation; do
  grep -q "\"$key\"" "$tmp/opt.json" || fail "key $key missing"
done
f=$(num objective "$tmp/opt.json")
awk -v f="$f" 'BEGIN{exit !(f < 1e-6)}' || fail "objective $f not ~0"
c=$(num count "$tmp/opt.json")
awk -v c="$c" 'BEGIN{exit !(c > 50)}' || fail "near-optimal count $c"
# correlation matrix [[1, r], [r, 1]]: the second number after "correlation"
r=$(awk '/"correlation"/{f=1; n=0; next} f{gsub(/[][ ,]/,""); if($0!=""){n++; if(n==2){print; exit}}}' "$tmp/opt.json")
awk -v r="$r" 'BEGIN{exit !(r < -0.999)}' || fail "near-optimal correlation $r, expected -1"

# 2. Constraint and analytic backend: Friedman #1 with target y = 20 under y >= 19 -> F ~ 0, feasible.
"$exe" optimize --backend analytic:friedman --target y=20 --constraint 'y>=19' --near-samples 1024 \
  --out "$tmp/fr.json" >"$tmp/log" 2>&1 || fail "friedman optimize failed: $(cat "$tmp/log")"
f=$(num objective "$tmp/fr.json")
awk -v f="$f" 'BEGIN{exit !(f < 1e-6)}' || fail "friedman objective $f"

# 3. Bad input.
expect_error "no response 'rom'" optimize --backend model:"$tmp/model.json" --target rom=0.5 --out "$tmp/out.json"
expect_error "responses: y" optimize --backend model:"$tmp/model.json" --target rom=0.5 --out "$tmp/out.json"
expect_error "y0.5" optimize --backend model:"$tmp/model.json" --target y0.5 --out "$tmp/out.json"
expect_error "not a finite number" optimize --backend model:"$tmp/model.json" --target y=abc --out "$tmp/out.json"
expect_error "y<3" optimize --backend model:"$tmp/model.json" --target y=1 --constraint 'y<3' --out "$tmp/out.json"
expect_error "unknown backend" optimize --backend lsdyna:x --target y=1 --out "$tmp/out.json"
expect_error "nofile.json" optimize --backend model:"$tmp/nofile.json" --target y=1 --out "$tmp/out.json"
echo "cli_optimize: ok"
