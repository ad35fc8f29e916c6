#!/usr/bin/env bash
# Crash safety: a study run is killed with SIGKILL at seeded random moments (during the DOE, the
# evaluations, the verification loop and the report), resumed each time, and must end with
# exactly the results of an uninterrupted run of the same study.
set -euo pipefail
prestretch=${1:?prestretch binary}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
RANDOM=20261213  # seeded: the same kill moments on every run of the test

write_study() {  # write_study DIR
  mkdir -p "$1"
  cat > "$1/study.toml" <<'EOF'
[study]
name = "resume"
output = "out"
[doe]
method = "lhs"
points = 48
seed = 3
[backend]
type = "analytic"
function = "friedman"
sleep = 0.1
[targets]
y = 16.0
[sobol]
samples = 512
bootstrap = 20
[optimizer]
starts = 3
near_optimal_samples = 500
[verification]
tolerance = 0.02
budget = 3
rerun_closest = 2
[run]
jobs = 2
EOF
}

# Columns that must agree: everything but attempts, wall time and host.
stable_points() { cut -d, -f1-4,6-11 "$1/out/report/points.csv"; }

write_study "$work/ref"
"$prestretch" study run "$work/ref/study.toml" --quiet > /dev/null

write_study "$work/killed"
kills=0 partial=0
for attempt in $(seq 1 40); do
  "$prestretch" study run "$work/killed/study.toml" --quiet > /dev/null 2>&1 &
  pid=$!
  # 50 ms .. 1.9 s
  delay=$(printf '0.%03d' $((RANDOM % 950 + 50)))
  [ $((RANDOM % 3)) -eq 0 ] && delay=1.$((RANDOM % 9))
  sleep "$delay"
  if kill -0 "$pid" 2>/dev/null; then
    kill -9 "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    kills=$((kills + 1))
    if [ -f "$work/killed/out/study.db" ]; then
      st=$("$prestretch" study status "$work/killed/out" --json)
      done_n=$(echo "$st" | grep -o '"done": [0-9]*' | grep -o '[0-9]*$')
      left=$(echo "$st" | grep -oE '"(pending|running)": [0-9]*' | awk '{s += $2} END {print s + 0}')
      if [ "$done_n" -gt 0 ] && [ "$left" -gt 0 ]; then partial=$((partial + 1)); fi
    fi
  else
    wait "$pid"  # it finished before the kill: must have succeeded
    break
  fi
done
# Finish whatever is left.
"$prestretch" study run "$work/killed/study.toml" --quiet > /dev/null

echo "kills: $kills (of which $partial left a partially evaluated study)"
if [ "$kills" -lt 3 ] || [ "$partial" -lt 1 ]; then
  echo "FAIL: the kills did not interrupt the study often enough to test resuming"
  exit 1
fi
status=0
for f in verification.csv accuracy.csv sobol_y.csv near_optimal.csv fe_vs_surrogate_y.csv; do
  if ! cmp -s "$work/ref/out/report/$f" "$work/killed/out/report/$f"; then
    echo "FAIL: $f differs after resuming"
    diff "$work/ref/out/report/$f" "$work/killed/out/report/$f" | head -5
    status=1
  fi
done
if ! diff <(stable_points "$work/ref") <(stable_points "$work/killed") > /dev/null; then
  echo "FAIL: points differ after resuming"
  diff <(stable_points "$work/ref") <(stable_points "$work/killed") | head -10
  status=1
fi
# Done points are never recomputed: each kill interrupts at most `jobs` (2) running points, so the
# attempts add up to at most one per point plus two per kill.
attempts=$(tail -n +2 "$work/killed/out/report/points.csv" | cut -d, -f5 | awk '{s += $1} END {print s}')
points=$(tail -n +2 "$work/killed/out/report/points.csv" | wc -l)
if [ "$attempts" -gt $((points + 2 * kills)) ]; then
  echo "FAIL: $attempts attempts for $points points after $kills kills: finished points were recomputed"
  status=1
fi
"$prestretch" study status "$work/killed/out"
[ $status -eq 0 ] && echo "resume: identical results after $kills kills"
exit $status
