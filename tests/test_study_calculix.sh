#!/usr/bin/env bash
# examples/calculix: a CalculiX model driven entirely by the command backend. The study must
# recover the Mooney-Rivlin constants behind its target forces (C10 = 0.5, C01 = 0.1 MPa, from
# the incompressible closed form; the FE block is nearly incompressible, so within 2 %).
set -euo pipefail
prestretch=${1:?prestretch binary}
root=${2:?source root}
command -v ccx > /dev/null || { echo "FAIL: ccx (Debian calculix-ccx) is not installed"; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$root"/examples/calculix/{study.toml,block.inp,mesh.inp} "$work/"
"$prestretch" study run "$work/study.toml" --quiet > "$work/run.log"
cat "$work/run.log"
last=$(tail -n 1 "$work/out/report/verification.csv")
echo "verification: $last"
echo "$last" | awk -F, '{
  ok = ($6 == 1) && ($5 <= 0.001) && ($7 > 0.49 && $7 < 0.51) && ($8 > 0.098 && $8 < 0.102)
  if (!ok) { print "FAIL: expected a verified optimum near C10 = 0.5, C01 = 0.1"; exit 1 }
}'
# The solver saw the design values at full precision and its output is kept in the work dir.
dir=$(ls -d "$work"/out/work/point-* | head -n 1)
grep -qE '^[0-9.e-]+, [0-9.e-]+, 0.002$' "$dir/block.inp" || { echo "FAIL: substituted line:"; grep -A1 MOONEY "$dir/block.inp"; exit 1; }
cat "$work"/out/work/point-*/block.inp | grep -A1 MOONEY | grep -qE '[0-9]\.[0-9]{15,}' ||
  { echo "FAIL: no design value written with full precision"; exit 1; }
[ -s "$dir/block.dat" ] && [ -f "$dir/stdout.txt" ] || { echo "FAIL: work dir incomplete"; ls "$dir"; exit 1; }
[ -s "$work/out/report.html" ] || { echo "FAIL: no report.html"; exit 1; }
echo "calculix study: ok"
