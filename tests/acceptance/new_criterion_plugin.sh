#!/usr/bin/env bash
# A new criterion plugin from its folder alone: writes plugins/criteria/<name>/
# (the plugin and its test, nothing else), builds both through the build's own
# globs, runs the test, finds the plugin in `frmdem plugins`, and crushes one
# sphere with it. Then, also on failure, removes the folder and what the build
# made of it, so the tree and the build are as they were.
# Usage: new_criterion_plugin.sh <source dir> <build dir>
set -euo pipefail
src=$(cd "$1" && pwd)
build=$(cd "$2" && pwd)
# A name no real plugin has, so a leftover can never be mistaken for one.
name=probe_$(od -An -N4 -tx4 /dev/urandom | tr -d ' ')
dir=$src/plugins/criteria/$name
tmp=$(mktemp -d)

step() { printf '[ step ] %s\n' "$*"; }
fail() { printf 'FAILED: %s\n' "$*" >&2; exit 1; }
# Each step under its own limit, so the clean-up still runs before ctest's timeout.
limited() { local s=$1; shift; timeout "$s" "$@"; }

# The tree as git sees it, without the build folder when it lies inside.
exclude=()
case $build/ in "$src"/*) exclude=(":(exclude)${build#"$src"/}") ;; esac
tree_state() { git -C "$src" status --porcelain --untracked-files=all -- . "${exclude[@]}"; }
have_git=0
git -C "$src" rev-parse --is-inside-work-tree > /dev/null 2>&1 && have_git=1

cleanup() {
  local status=$?
  set +e
  trap - EXIT INT TERM
  step "clean-up"
  rm -rf "$dir"
  rm -f "$build/lib/frmdem/plugins/frmdem-criterion-$name.so" "$build/bin/test-criterion-$name"
  rm -rf "$build/plugins/CMakeFiles/frmdem-criterion-$name.dir" "$build/plugins/CMakeFiles/test-criterion-$name.dir"
  rm -f "$build/plugins/test-criterion-$name"\[*  # the gtest_discover_tests lists
  if ! limited 240 cmake "$build" > "$tmp/reconfigure.log" 2>&1; then
    cat "$tmp/reconfigure.log"
    echo "FAILED: cmake $build after removing the folder" >&2
    status=1
  fi
  # The list of plugins is as before, but rewritten twice: give it back its
  # time, or the next build links the tests that depend on it again.
  cmp -s "$stamp" "$tmp/stamp" && touch -r "$tmp/stamp" "$stamp"
  local left
  left=$(find "$build" -name "*$name*")
  if [ -n "$left" ]; then
    printf 'FAILED: left in the build:\n%s\n' "$left" >&2
    status=1
  fi
  if ((have_git)) && [ "$(tree_state)" != "$before" ]; then
    echo "FAILED: the tree is not as before:" >&2
    diff <(echo "$before") <(tree_state) >&2
    status=1
  fi
  rm -rf "$tmp"
  exit $status
}

before=""
((have_git)) && before=$(tree_state)
stamp=$build/plugins/plugin-targets.txt
cp -p "$stamp" "$tmp/stamp" 2> /dev/null || true
[ -e "$dir" ] && fail "$dir exists"
trap cleanup EXIT
trap 'exit 130' INT TERM
t0=$SECONDS

step "write $dir"
mkdir -p "$dir"
cat > "$dir/$name.cpp" << EOF
// A fixed normal-force threshold: a grain fails when its largest normal
// contact force reaches \`force\`, whatever its size.
#include <frmdem/plugin/plugin.hpp>

#include <span>
#include <vector>

namespace frmdem {
namespace {

class FixedForce final : public Criterion {
 public:
  explicit FixedForce(const config::Params& p) : force_(p.quantity("force")) {}

  std::uint32_t needs() const override { return kNeedMaxNormalForce; }

  void assign_strength(Particles& p, std::span<const Index> which, std::uint64_t) override {
    for (const Index i : which) p.strength[i] = force_;
  }

  void select(const BreakageView& view, std::vector<FailingParticle>& out) override {
    const Particles& p = view.particles;
    if (view.max_normal_force.size() < p.size()) return;  // the kernel did not accumulate forces
    for (Index i = 0; i < p.size(); ++i) {
      if (p.flags[i] & kFlagUnbreakable || p.strength[i] <= 0) continue;
      if (view.max_normal_force[i] >= p.strength[i]) out.push_back({i, view.max_normal_force[i], p.strength[i]});
    }
  }

 private:
  double force_;
};

PluginInfo info() {
  PluginInfo i;
  i.name = "$name";
  i.kind = PluginKind::Criterion;
  i.version = "1.0";
  i.summary = "fails when the largest normal contact force reaches a fixed force";
  i.params = {config::bounded(config::quantity("force", "N", "1 N", "normal contact force a grain fails at"), 0.0)};
  return i;
}

}  // namespace
}  // namespace frmdem

FRMDEM_CRITERION_PLUGIN(frmdem::FixedForce, frmdem::info)
EOF
cat > "$dir/test_$name.cpp" << EOF
// select() picks exactly the grains whose largest normal contact force
// reaches the threshold, never an unbreakable one.
#include "frmdem_test/support.hpp"

#include <frmdem/plugin/criterion.hpp>

#include <gtest/gtest.h>

#include <vector>

using namespace frmdem;

TEST(ProbeCriterion, SelectsExactlyTheGrainsAtOrOverTheForce) {
  auto& reg = test::registry();
  const auto& info = reg.find(PluginKind::Criterion, "$name").info;
  auto c = reg.make_criterion("$name", config::validate(YAML::Load("{force: 2 N}"), info.params, "<test>", "$name"));
  EXPECT_EQ(c->needs(), kNeedMaxNormalForce);
  Particles p;
  for (int k = 0; k < 5; ++k) p.add(test::sphere(Vec3(0.01 * k, 0, 0), 1e-3));
  p.flags[4] |= kFlagUnbreakable;
  const std::vector<Index> all = {0, 1, 2, 3, 4};
  c->assign_strength(p, all, 1);
  const std::vector<double> f = {1.0, 2.5, 1.999, 2.0, 9.0};
  std::vector<FailingParticle> out;
  c->select(BreakageView{p, f, {}, 0.0}, out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].index, 1u);
  EXPECT_EQ(out[1].index, 3u);
  EXPECT_EQ(out[0].threshold, 2.0);
  EXPECT_EQ(out[1].value, 2.0);
}
EOF
if ((have_git)); then
  # The folder is all that is new.
  added=$(diff <(echo "$before") <(tree_state) | grep '^>' || true)
  expected=$(printf '> ?? plugins/criteria/%s/%s.cpp\n> ?? plugins/criteria/%s/test_%s.cpp' "$name" "$name" "$name" "$name")
  [ "$added" = "$expected" ] || fail "the tree changed by more than the folder: $added"
fi

# A Makefile build knows a target's name only once cmake has run again, so
# configure first; the CONFIGURE_DEPENDS globs find the folder.
step "cmake $build"
limited 240 cmake "$build" > "$tmp/configure.log" 2>&1 || { cat "$tmp/configure.log"; fail "cmake $build"; }
step "build frmdem-criterion-$name test-criterion-$name"
limited 900 cmake --build "$build" --target "frmdem-criterion-$name" "test-criterion-$name" -j2 > "$tmp/build.log" 2>&1 ||
  { tail -50 "$tmp/build.log"; fail "build"; }
[ -f "$build/lib/frmdem/plugins/frmdem-criterion-$name.so" ] || fail "no plugin library"
t_build=$SECONDS

step "run test-criterion-$name"
limited 120 "$build/bin/test-criterion-$name" > "$tmp/test.log" 2>&1 || { cat "$tmp/test.log"; fail "its test"; }
cat "$tmp/test.log"
grep -q '^\[  PASSED  \] 1 test\.' "$tmp/test.log" || fail "not exactly one test passed"

step "frmdem plugins"
limited 60 "$build/bin/frmdem" plugins > "$tmp/plugins.log" 2>&1 || { cat "$tmp/plugins.log"; fail "frmdem plugins"; }
grep -q "criterion $name (version 1.0" "$tmp/plugins.log" || { cat "$tmp/plugins.log"; fail "$name not listed"; }

step "crush one sphere with it"
# examples/crush_single.yaml with the new criterion and dfm: 2 N breaks the
# sphere well before the stage's time limit.
mkdir -p "$tmp/run/data"
cp "$src/examples/data/single_sphere.xyzr" "$tmp/run/data/"
awk -v name="$name" '
  /^breakage:/ { print "breakage: {criterion: {type: " name ", force: 2 N}, layout: {type: dfm}}\n"; skip = 1; next }
  /^protocol:/ { skip = 0 }
  !skip' "$src/examples/crush_single.yaml" > "$tmp/run/run.yaml"
grep -q "type: $name" "$tmp/run/run.yaml" || fail "run file not written"
limited 180 "$build/bin/frmdem" run "$tmp/run/run.yaml" --threads 1 --quiet --out "$tmp/run/out" > "$tmp/run.log" 2>&1 ||
  { cat "$tmp/run.log"; fail "frmdem run"; }
python3 - "$tmp/run/out/summary.json" "$name" << 'EOF' || fail "summary.json"
import json, sys
b = json.load(open(sys.argv[1]))["breakage"]
print(f"[ measured ] {b['criterion']}: {b['events']} event(s), force at breakage {b['first_event']['value']:.4f} N")
assert b["criterion"] == sys.argv[2], b["criterion"]
assert b["events"] >= 1, "no particle broke"
assert 2.0 <= b["first_event"]["value"] < 2.1, b["first_event"]
EOF
printf '[ measured ] write, configure and build %d s, in all %d s before the clean-up\n' "$t_build" "$((SECONDS - t0))"
