// The output section of a run file: frames, the section, void fields.
#include "run/load.hpp"
#include "run/sections.hpp"

#include <fmt/format.h>

namespace frmdem::load {

using namespace config;

namespace {

Vec3 vec3(const std::vector<double>& v) { return Vec3(v[0], v[1], v[2]); }

// output.section: true, false or {spacing, width}.
void section(const Context& c, const Params& out, YAML::Node& res) {
  SectionOutput& so = c.spec.output.section;
  so = SectionOutput{};
  if (out.given("section")) {
    const YAML::Node sn = yaml_of(out, "section");
    if (sn.IsMap()) {
      const Params sp = validate(sn, sections::section(), c.file, "output.section");
      so.on = true;
      so.settings = {sp.quantity("spacing"), sp.quantity("width")};
      res["section"] = resolved(sp);
    } else {
      bool on = false;
      if (!sn.IsScalar() || !YAML::convert<bool>::decode(sn, on))
        fail_at(c, sn, "output.section must be true, false or a map {spacing, width}");
      so.on = on;
      if (on) {
        const Params sp = validate(YAML::Node(YAML::NodeType::Map), sections::section(), c.file, "output.section");
        so.settings = {sp.quantity("spacing"), sp.quantity("width")};
        res["section"] = resolved(sp);
      }
    }
  }
  if (!so.on) res["section"] = false;
}

voids::Region voids_region(const Context& c, const YAML::Node& rn, YAML::Node& res) {
  if (!rn.IsMap())
    fail_at(c, rn, "output.voids.region must be a map: {shape: box, lo, hi} or {shape: cylinder, center, radius, z_min, z_max}");
  if (!rn["shape"]) fail_at(c, rn, "missing required key 'shape' in output.voids.region (box or cylinder)");
  const std::string shape = scalar_text(rn["shape"], c.file, "output.voids.region.shape");
  if (shape != "box" && shape != "cylinder")
    fail_at(c, rn["shape"], "output.voids.region shape must be box or cylinder, got '" + shape + "'");
  const Params rg = validate(rn, sections::voids_region(shape), c.file, "output.voids.region (" + shape + ")");
  voids::Region region;
  if (shape == "box") {
    region.shape = voids::Region::Shape::Box;
    region.lo = vec3(rg.quantities("lo"));
    region.hi = vec3(rg.quantities("hi"));
    if (!(region.hi.array() > region.lo.array()).all()) fail_at(c, rn, "a box region needs hi above lo in x, y and z");
  } else {
    region.shape = voids::Region::Shape::Cylinder;
    region.center = vec3(rg.quantities("center"));
    region.radius = rg.quantity("radius");
    region.z_min = rg.quantity("z_min");
    region.z_max = rg.quantity("z_max");
    if (!(region.radius > 0) || !(region.z_max > region.z_min))
      fail_at(c, rn, "a cylinder region needs radius > 0 and z_max > z_min");
  }
  res = resolved(rg);
  return region;
}

// output.voids: {every, voxel, cell, bins, min_pore_voxels, region}.
void voids(const Context& c, const Params& out, YAML::Node& res) {
  if (!out.given("voids")) return;
  const Params vp = validate(yaml_of(out, "voids"), sections::voids(), c.file, "output.voids");
  VoidsOutput v{};
  v.every = vp.quantity("every");
  v.options.voxel = vp.quantity("voxel");
  v.options.cell = vp.quantity("cell");
  v.options.bins = static_cast<int>(vp.integer("bins"));
  v.options.min_component_voxels = static_cast<std::uint64_t>(vp.integer("min_pore_voxels"));
  v.where = out.where("voids");
  YAML::Node rv = resolved(vp);
  if (vp.given("region")) {
    YAML::Node rr;
    v.region = voids_region(c, yaml_of(vp, "region"), rr);
    rv["region"] = rr;
  }
  res["voids"] = rv;
  c.spec.output.voids = v;
}

}  // namespace

void output(const Context& c, const Params& top) {
  const Params out = sub(c, top, "output", sections::output(), "output");
  OutputSpec& o = c.spec.output;
  o.vtk = out.boolean("vtk");
  o.force_chains = out.boolean("force_chains");
  o.progress_every = out.quantity("progress_every");
  o.health_every = static_cast<std::uint64_t>(out.integer("health_every"));
  o.max_overlap = out.quantity("max_overlap");
  o.checkpoint_every = out.quantity("checkpoint_every");
  YAML::Node res = resolved(out);
  section(c, out, res);
  // Frames are written only with vtk: a field asked for without them would silently be missing.
  if (!o.vtk) {
    if (o.force_chains) out.fail("force_chains", "force_chains needs `vtk: true` (it is written with each VTK frame)");
    if (o.section.on) out.fail("section", "section needs `vtk: true` (it is written with each VTK frame)");
  }
  voids(c, out, res);
  c.resolved["output"] = res;
}

}  // namespace frmdem::load
