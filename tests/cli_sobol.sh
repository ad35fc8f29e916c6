#!/usr/bin/env bash
# prestretch sobol: analytic and batch backends, JSON keys and values, bad input -> exit != 0,
# a clear message and no output file.
set -u
exe=${1:?prestretch binary}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# expect_error "message fragment" args...: non-zero exit, message on stderr, no $tmp/out.json
expect_error() {
  local want=$1; shift
  rm -f "$tmp/out.json"
  if "$exe" "$@" >"$tmp/stdout" 2>"$tmp/stderr"; then fail "exit 0 for: $*"; fi
  grep -qF -- "$want" "$tmp/stderr" || { cat "$tmp/stderr"; fail "no '$want' in the message for: $*"; }
  [ ! -e "$tmp/out.json" ] || fail "output file left behind for: $*"
  ls "$tmp" | grep -q '\.tmp' && fail "temporary file left behind for: $*"
  return 0
}

# 1. Ishigami: keys present, first-order index of x2 near 0.4424, evaluations counted.
"$exe" sobol --backend analytic:ishigami --samples 20480 --seed 3 --bootstrap 100 --out "$tmp/s.json" >"$tmp/log" ||
  fail "sobol ishigami failed: $(cat "$tmp/log")"
for key in names first total first_ci total_ci shares_first shares_total evaluations; do
  grep -q "\"$key\"" "$tmp/s.json" || fail "key $key missing"
done
grep -q '"evaluations": 20480' "$tmp/s.json" || fail "evaluations not 20480"
# first = [S1, S2, S3] printed one per line after "first": [
s2=$(awk '/"first": \[/{f=1; n=0; next} f&&/\]/{f=0} f{n++; if(n==2){gsub(/[ ,]/,""); print}}' "$tmp/s.json")
awk -v s="$s2" 'BEGIN{exit !(s > 0.43 && s < 0.455)}' || fail "S2 = $s2, expected 0.4424 +- 0.012"
grep -q "x2" "$tmp/log" || fail "no human summary"

# 2. Batch program over --var: y = a + 2 b on [0,1]^2 is additive: S_a = 1/5, S_b = 4/5.
cat >"$tmp/prog.sh" <<'PROG'
#!/bin/sh
awk -F, 'NR==1{for(i=1;i<=NF;i++) c[$i]=i; print "y"; next} {printf "%.17g\n", $c["a"] + 2*$c["b"]}' "$1" >"$2"
PROG
chmod +x "$tmp/prog.sh"
"$exe" sobol --backend "batch:'$tmp/prog.sh' {in} {out}" --var a=0:1 --var b=0:1 --samples 4096 \
  --out "$tmp/b.json" >"$tmp/log" 2>&1 || fail "batch sobol failed: $(cat "$tmp/log")"
sb=$(awk '/"first": \[/{f=1; n=0; next} f&&/\]/{f=0} f{n++; if(n==2){gsub(/[ ,]/,""); print}}' "$tmp/b.json")
awk -v s="$sb" 'BEGIN{exit !(s > 0.79 && s < 0.81)}' || fail "S_b = $sb, expected 0.8"

# 3. Model backend: an RBF fitted (prestretch fit) to y = a + 2 b on a 6 x 6 grid reproduces it
#    exactly (linear tail), so S_b = 0.8 again.
awk 'BEGIN{print "a,b,y"; for(i=0;i<6;i++) for(j=0;j<6;j++){a=i/5; b=j/5; printf "%.17g,%.17g,%.17g\n", a, b, a+2*b}}' \
  >"$tmp/samples.csv"
"$exe" fit "$tmp/samples.csv" --response y --out "$tmp/model.json" >"$tmp/fit.log" 2>&1 || fail "fit failed"
"$exe" sobol --backend model:"$tmp/model.json" --samples 4096 --out "$tmp/m.json" >"$tmp/log" 2>&1 ||
  fail "model sobol failed: $(cat "$tmp/log")"
sm=$(awk '/"first": \[/{f=1; n=0; next} f&&/\]/{f=0} f{n++; if(n==2){gsub(/[ ,]/,""); print}}' "$tmp/m.json")
awk -v s="$sm" 'BEGIN{exit !(s > 0.79 && s < 0.81)}' || fail "model S_b = $sm, expected 0.8"
rm -f "$tmp/model.json"

# 4. Bad input.
expect_error "unknown backend" sobol --backend abaqus:x --samples 1000 --out "$tmp/out.json"
expect_error "analytic:ishigami" sobol --backend abaqus:x --samples 1000 --out "$tmp/out.json"
expect_error "unknown analytic function 'rosen'" sobol --backend analytic:rosen --samples 1000 --out "$tmp/out.json"
expect_error "too small" sobol --backend analytic:ishigami --samples 6 --out "$tmp/out.json"
expect_error "no variable 'zz'" sobol --backend analytic:ishigami --var zz=0:1 --samples 1000 --out "$tmp/out.json"
expect_error "declares no variables" sobol --backend "batch:'$tmp/prog.sh' {in} {out}" --samples 1000 --out "$tmp/out.json"
expect_error "x1" sobol --backend analytic:ishigami --var x1=1:0 --samples 1000 --out "$tmp/out.json"
expect_error "no such response" sobol --backend analytic:ishigami --response z --samples 1000 --out "$tmp/out.json"
printf '#!/bin/sh\necho "mesh file missing" >&2\nexit 2\n' >"$tmp/bad.sh"
chmod +x "$tmp/bad.sh"
expect_error "mesh file missing" sobol --backend "batch:'$tmp/bad.sh' {in} {out}" --var a=0:1 --samples 1000 \
  --out "$tmp/out.json"
expect_error "model.json" sobol --backend model:"$tmp/model.json" --samples 1000 --out "$tmp/out.json"
echo "cli_sobol: ok"
