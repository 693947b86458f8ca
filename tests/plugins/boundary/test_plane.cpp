// A real, minimal boundary for the loader tests: a fixed plane z = height,
// pushing particles up (+z) when they reach below it.
#include <frmdem/plugin/plugin.hpp>

#include <span>

namespace {

using namespace frmdem;

class TestPlane final : public Boundary {
 public:
  explicit TestPlane(double height) : height_(height) {}

  void advance(const StepInfo&) override {}  // fixed: never moves

  void detect(const Particles& p, WallContacts& out) override {
    for (Index i = 0; i < p.size(); ++i) contact(p, i, out);
  }

  void detect_some(const Particles& p, std::span<const Index> which, WallContacts& out) const override {
    for (const Index i : which) contact(p, i, out);
  }

  void reactions(const WallContacts& c, const Particles&) override {
    // The wall feels the opposite of what it pushes on the particles.
    force_ = Vec3::Zero();
    for (const Vec3& f : c.force) force_ -= f;
    contacts_ = c.size();
  }

  BoundaryState state() const override {
    BoundaryState s;
    s.mode = "fixed";
    s.position = Vec3(0, 0, height_);
    s.force = force_;
    s.contacts = contacts_;
    s.geometry = {{"z", height_}};
    return s;
  }

  double friction() const override { return 0.4; }

 private:
  // Shared by detect and detect_some, so the two cannot disagree.
  void contact(const Particles& p, Index i, WallContacts& out) const {
    const double overlap = p.radius[i] - (p.pos[i].z() - height_);
    if (overlap > 0) out.push(i, overlap, Vec3(0, 0, 1), Vec3::Zero());
  }

  double height_;
  Vec3 force_ = Vec3::Zero();
  std::size_t contacts_ = 0;
};

PluginInfo test_plane_info() {
  PluginInfo info;
  info.name = "test_plane";
  info.kind = PluginKind::Boundary;
  info.version = "1.2.0";
  info.summary = "fixed plane z = height (loader test)";
  info.params = {config::quantity("height", "m", "0 m", "height of the plane")};
  return info;
}

Boundary* make_test_plane(const config::Params& params) { return new TestPlane(params.quantity("height")); }

const PluginEntry* test_plane_entry() {
  static const PluginEntry entry{kPluginApiVersion, &test_plane_info, &make_test_plane, nullptr, nullptr};
  return &entry;
}

}  // namespace

FRMDEM_PLUGIN(test_plane_entry)
