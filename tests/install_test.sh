#!/bin/sh
# `cmake --install` into a temporary prefix: the installed frmdem finds its
# library, its plugins and its Python tools relative to itself, with the
# source and build trees out of reach.
# Usage: tests/install_test.sh BUILD_DIR SOURCE_DIR
set -eu
build=$1
src=$2
prefix=$(mktemp -d /tmp/frmdem-install.XXXXXX)
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build" --prefix "$prefix" >/dev/null
test -f "$prefix/share/frmdem/tools/campaign_plots.py" || { echo "no tools in $prefix/share/frmdem/tools"; exit 1; }
plugins=$(env -u FRMDEM_PLUGIN_PATH "$prefix/bin/frmdem" plugins)
for p in "criterion max_contact_force" "layout dfm" "layout expansion" "boundary platen" "boundary membrane"; do
  set -- $p
  echo "$plugins" | grep -q "^$1 $2 (version .*$prefix/.*lib/frmdem/plugins/frmdem-$1-$2.so)" ||
    { echo "installed frmdem does not list $1 $2 from $prefix:"; echo "$plugins"; exit 1; }
done
cd "$src"
env -u FRMDEM_PLUGIN_PATH "$prefix/bin/frmdem" check examples/crush_single.yaml | grep -q ": OK (" || exit 1
echo "installed into $prefix: plugins, tools and a run file check work"
