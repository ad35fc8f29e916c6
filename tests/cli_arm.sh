#!/usr/bin/env bash
# prestretch arm: the coarse model is written with its tet table and read back as a user mesh;
# bad pre-stretches, an unknown mesh level and a user mesh without a required group fail with a
# message naming the culprit, before any solve and without writing a result.
set -euo pipefail
bin=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$bin" arm mesh --mesh coarse --out "$work/model" > "$work/table.txt"
for f in arm.msh arm_muscles.vtu arm_bones.vtp tet_counts.json; do test -s "$work/model/$f"; done
# Five muscles, and a total row equal to the sum of the muscle rows.
test "$(grep -cE '^(anconeus|biceps|brachialis|brachioradialis|triceps) ' "$work/table.txt")" = 5
sum=$(awk '$1 ~ /^(anconeus|biceps|brachialis|brachioradialis|triceps)$/ {s += $2} END {print s}' "$work/table.txt")
total=$(awk '$1 == "total" {print $2}' "$work/table.txt")
test "$sum" = "$total"
test "$total" -le 8000   # the coarse level: at most about 8k tets

# The written .msh reads back as a user mesh with the same counts.
"$bin" arm mesh --msh "$work/model/arm.msh" --out "$work/again" > "$work/table2.txt"
test "$(awk '$1 == "total" {print $2}' "$work/table2.txt")" = "$total"

expect_error() {   # expect_error PATTERN ARGS... : non-zero exit, PATTERN on stderr, no result
  local pattern=$1
  shift
  if "$bin" "$@" 2> "$work/err.txt"; then
    echo "accepted: $*"
    exit 1
  fi
  grep -q -- "$pattern" "$work/err.txt" || { echo "expected '$pattern', got:"; cat "$work/err.txt"; exit 1; }
  test ! -e "$work/result.json"
}
good=an=0.41137,bi=0.1574,ba=0.35413,br=0.19412
expect_error "tr=0.6 is outside \[0.05, 0.45\]" arm run --prestretch "$good,tr=0.6" --out "$work/result.json"
expect_error "unknown muscle 'xx'" arm run --prestretch "$good,xx=0.2" --out "$work/result.json"
expect_error "unknown mesh level 'huge'" arm run --prestretch "$good,tr=0.3" --mesh huge --out "$work/result.json"
expect_error "--atol: Value -1 not in range" arm run --prestretch "$good,tr=0.3" --atol -1 --out "$work/result.json"
sed 's/"biceps.insertion"/"biceps.ins"/' "$work/model/arm.msh" > "$work/bad.msh"
expect_error "bad.msh: missing physical group 'biceps.insertion'" \
  arm run --prestretch "$good,tr=0.3" --msh "$work/bad.msh" --out "$work/result.json"
expect_error "exact-sections applies to the built-in meshes, not to --msh" \
  arm run --prestretch "$good,tr=0.3" --msh "$work/model/arm.msh" --options exact-sections --out "$work/result.json"
expect_error "fibre-frame must be mesh or unstretched, not 'bogus'" \
  arm run --prestretch "$good,tr=0.3" --options fibre-frame=bogus --out "$work/result.json"
expect_error "give the mesh with --mesh or --msh" \
  arm run --prestretch "$good,tr=0.3" --options medium --out "$work/result.json"
echo ok
