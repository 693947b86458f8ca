// A plugin whose declared name is not the one its library is named after
// (frmdem-boundary-test_misnamed.so declares 'test_other_name'): refused, so
// that a plugin is always found under the name its folder and file give.
#include <frmdem/plugin/plugin.hpp>

namespace {

using namespace frmdem;

class Nothing final : public Boundary {
 public:
  explicit Nothing(const config::Params&) {}
  void advance(const StepInfo&) override {}
  void detect(const Particles&, WallContacts&) override {}
  void detect_some(const Particles&, std::span<const Index>, WallContacts&) const override {}
  void reactions(const WallContacts&, const Particles&) override {}
  BoundaryState state() const override { return {}; }
  double friction() const override { return 0; }
};

PluginInfo misnamed_info() {
  return PluginInfo{"test_other_name", PluginKind::Boundary, "1",
                    "declares a name its library is not named after (loader test)", {}, {}};
}

}  // namespace

FRMDEM_BOUNDARY_PLUGIN(Nothing, misnamed_info)
