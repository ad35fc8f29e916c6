#!/usr/bin/env bash
# The README's install command and .ci/packages must list the same Debian packages.
set -u
root=${1:?source root}
readme=$(grep -m1 'apt-get install' "$root/README.md" | sed 's/.*--no-install-recommends //; s/ &&.*//' | tr ' ' '\n' | sort)
ci=$(tr ' ' '\n' < "$root/.ci/packages" | sed '/^$/d' | sort)
if [ "$readme" != "$ci" ]; then
  echo "README.md install command and .ci/packages differ:"; diff <(echo "$readme") <(echo "$ci"); exit 1
fi
echo "packages: $(echo "$ci" | wc -l) listed in both"
