#!/usr/bin/env bash
# prestretch fe run: a box in tension writes a JSON summary and a VTU/PVD series; a bad problem
# file fails with the file and line and leaves no summary behind.
set -euo pipefail
bin=$1
root=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$bin" fe run "$root/examples/fe/box_tension.toml" --vtu "$work/vtu" --out "$work/summary.json" --quiet
test -s "$work/summary.json"
test -s "$work/vtu/step.pvd"
ls "$work/vtu"/step_*.vtu >/dev/null
grep -q '"converged": true' "$work/summary.json"
grep -q '"reaction_force_N"' "$work/summary.json"
grep -q '"volume_averaging": "patch"' "$work/summary.json"

sed 's/^preset = "muscle"/preset = "muscle"\nbulk = 3/' "$root/examples/fe/box_tension.toml" > "$work/bad.toml"
if "$bin" fe run "$work/bad.toml" --out "$work/bad.json" 2> "$work/err.txt"; then
  echo "bad problem file accepted"; exit 1
fi
grep -q "bad.toml:[0-9]*: unknown key 'bulk'" "$work/err.txt" || { cat "$work/err.txt"; exit 1; }
test ! -e "$work/bad.json"
echo ok
