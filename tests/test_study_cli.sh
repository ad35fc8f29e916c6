#!/usr/bin/env bash
# prestretch study: bad input is a clear error before any evaluation, and existing results are
# left untouched; status and report work on an output dir.
set -uo pipefail
prestretch=${1:?prestretch binary}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
# expect_error NEEDLE CMD...: exit status 1 and NEEDLE in stderr
expect_error() {
  local needle=$1; shift
  local err
  err=$("$@" 2>&1 >/dev/null); local rc=$?
  [ $rc -eq 1 ] || fail "'$*' exited $rc, expected 1 (stderr: $err)"
  echo "$err" | grep -qF -- "$needle" || fail "'$*': stderr lacks '$needle': $err"
}
cd "$work"

# 1. An unknown key names the file and its line.
printf '[doe]\npoints = 10\n[backend]\ntype = "analytic"\nfunction = "ishigami"\nsleeep = 1\n' > typo.toml
expect_error "typo.toml:6:10: unknown key 'backend.sleeep'" "$prestretch" study run typo.toml
[ ! -e study-output ] || fail "a bad study file created the output dir"

# 2. A missing executable: an error before anything is evaluated, no database created.
cat > missing.toml <<'T'
[study]
output = "missing-out"
responses = ["y"]
[variables]
x = [0, 1]
[doe]
points = 5
[backend]
type = "command"
command = ["prestretch-no-such-solver", "{{x}}"]
T
expect_error "executable 'prestretch-no-such-solver' not found" "$prestretch" study run missing.toml
[ ! -e missing-out/study.db ] || fail "a database was created for a study that cannot run"

# 3. A run, then the same output dir with another study: refused, results untouched.
cat > a.toml <<'T'
[study]
output = "shared"
[doe]
method = "lhs"
points = 12
seed = 1
[backend]
type = "analytic"
function = "ishigami"
[sobol]
samples = 256
[verification]
budget = 0
T
"$prestretch" study run a.toml --quiet > run.log || fail "study run failed: $(cat run.log)"
grep -q "12 done, 0 failed, 0 pending of 12 points" run.log || fail "unexpected summary: $(cat run.log)"
cp shared/report/points.csv points-before.csv
sed 's/seed = 1/seed = 2/' a.toml > b.toml
expect_error "belongs to another study" "$prestretch" study run b.toml
cmp -s shared/report/points.csv points-before.csv || fail "the refused run changed the report"
"$prestretch" study status shared > status.txt || fail "status failed"
grep -q "12 points: 12 done, 0 failed, 0 pending" status.txt || fail "status: $(cat status.txt)"
"$prestretch" study status shared --json | grep -q '"done": 12' || fail "status --json"

# 4. An unwritable output dir (a file in the way).
echo x > blocker
sed 's/output = "shared"/output = "blocker\/sub"/' a.toml > c.toml
expect_error "cannot create the output dir" "$prestretch" study run c.toml

# 5. `study report` rebuilds the report from the database alone.
rm -rf shared/report shared/report.json shared/report.html
"$prestretch" study report shared > /dev/null || fail "study report failed"
cmp -s shared/report/points.csv points-before.csv || fail "rebuilt points.csv differs"
[ -s shared/report.json ] && [ -s shared/report.html ] || fail "report.json/html not rebuilt"
expect_error "no study database" "$prestretch" study status nowhere

# 6. Targets no sampled value comes near: a warning, the study still completes.
sed 's/budget = 0/budget = 1/' a.toml | sed 's/output = "shared"/output = "far"/' > far.toml
printf '[targets]\ny = 1000\n' >> far.toml
"$prestretch" study run far.toml --quiet > far.log 2>&1 || fail "far study failed: $(cat far.log)"
grep -q "outside the sampled range" far.log || fail "no warning for an unreachable target: $(cat far.log)"
echo "study cli: ok"
