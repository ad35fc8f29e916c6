#!/usr/bin/env bash
# mpirun -n 3 prestretch study run: rank 0 owns the database, ranks 1-2 evaluate; the results must
# equal a serial run of the same study exactly (points, fits, Sobol, verification).
set -euo pipefail
prestretch=${1:?prestretch binary}
command -v mpirun > /dev/null || { echo "FAIL: mpirun (Debian openmpi-bin) is not installed"; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# Running as root (CI containers) needs OpenMPI's explicit consent; leaks inside the MPI library
# are not ours to report in the sanitizer build.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl=self,vader
export ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0
for d in serial mpi; do
  mkdir -p "$work/$d"
  cat > "$work/$d/study.toml" <<'T'
[study]
name = "mpi"
output = "out"
[doe]
method = "lhs"
points = 30
seed = 9
[backend]
type = "analytic"
function = "ishigami"
sleep = 0.01
[targets]
y = 3.0
[sobol]
samples = 512
bootstrap = 20
[optimizer]
starts = 3
near_optimal_samples = 500
[verification]
tolerance = 0.05
budget = 2
rerun_closest = 1
T
done
"$prestretch" study run "$work/serial/study.toml" --quiet --jobs 1 > "$work/serial.log"
mpirun -n 3 --oversubscribe "$prestretch" study run "$work/mpi/study.toml" --quiet > "$work/mpi.log"
cat "$work/mpi.log"
grep -q "MPI worker ranks" "$work/mpi.log" || { echo "FAIL: the run was not distributed"; exit 1; }
# Every design point was evaluated by a worker rank, none by rank 0.
hosts=$(tail -n +2 "$work/mpi/out/report/points.csv" | awk -F, '{print $NF}' | sed 's/.*\///' | sort | uniq -c)
echo "$hosts"
echo "$hosts" | grep -q "rank1" && echo "$hosts" | grep -q "rank2" || { echo "FAIL: not both worker ranks evaluated"; exit 1; }
status=0
for f in verification.csv accuracy.csv sobol_y.csv near_optimal.csv; do
  cmp -s "$work/serial/out/report/$f" "$work/mpi/out/report/$f" || { echo "FAIL: $f differs"; status=1; }
done
# points: id, stage, iteration, status, attempts, x1..x3, y (not wall time and host)
diff <(cut -d, -f1-9 "$work/serial/out/report/points.csv") <(cut -d, -f1-9 "$work/mpi/out/report/points.csv") ||
  { echo "FAIL: points differ"; status=1; }
[ $status -eq 0 ] && echo "mpi: identical to the serial run"
exit $status
