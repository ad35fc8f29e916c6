#!/usr/bin/env bash
# The data flows one way (DESIGN.md): the four libraries never include fe_backend, study or cli;
# the FE core never includes the arm model; no library includes the study or the command line.
set -u
root=${1:?source root}
status=0
forbid() {  # forbid DIR PATTERN WHY
  local hits
  hits=$(grep -rnE "#include[[:space:]]*[\"<]($2)/" "$root/$1" --include='*.hpp' --include='*.cpp' 2>/dev/null)
  if [ -n "$hits" ]; then
    echo "layering violation: $1 must not include $2 ($3):"
    echo "$hits"
    status=1
  fi
}
for lib in doe surrogate sensitivity optimizer; do
  forbid "$lib" "fe_backend|study|cli" "the libraries know nothing of FE or of the study"
done
forbid fe_backend/fe "fe_backend/arm|study|cli" "the FE core never includes the arm model"
forbid fe_backend "study|cli" "backends know nothing of the study"
forbid study "cli" "the study runner is usable without the command line"
[ $status -eq 0 ] && echo "layering: ok"
exit $status
