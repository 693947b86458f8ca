// The protocol of a run file: each stage, its stop conditions, output
// intervals and boundary settings, checked by the boundaries' plugins.
#include <frmdem/config/suggest.hpp>

#include "run/load.hpp"
#include "run/sections.hpp"

#include <fmt/format.h>

namespace frmdem::load {

using namespace config;

namespace {

Params stop(const Context& c, const Params& st_params, const std::string& ctx, StageSpec& st) {
  Params stop = validate(yaml_of(st_params, "stop"), sections::stop(), c.file, ctx + ".stop");
  st.max_time = stop.quantity("time");
  st.max_steps = static_cast<std::uint64_t>(stop.integer("steps"));
  st.stop_axial_strain = stop.quantity("axial_strain");
  st.stop_breakage_events = static_cast<std::uint64_t>(stop.integer("breakage_events"));
  return stop;
}

void settled(const Context& c, const Params& stop, const std::string& ctx, StageSpec& st, YAML::Node& rstop) {
  if (!stop.given("settled")) return;
  const Params se = validate(yaml_of(stop, "settled"), sections::settled(), c.file, ctx + ".stop.settled");
  st.settle_ke = se.quantity("kinetic_energy");
  st.settle_unbalanced = se.quantity("unbalanced_force");
  st.settle_after = se.quantity("after");
  st.settle_stress = se.quantity("stress");
  if (!st.settles()) throw ConfigError(se.map_location(), "settled needs kinetic_energy, unbalanced_force and/or stress");
  rstop["settled"] = resolved(se);
}

// protocol[k].boundaries: {name: settings}, each validated by its plugin.
void controls(const Context& c, const Params& st_params, const std::string& ctx, StageSpec& st, YAML::Node& rs) {
  if (!st_params.given("boundaries")) return;
  const YAML::Node bc = yaml_of(st_params, "boundaries");
  if (!bc.IsMap()) fail_at(c, bc, ctx + ".boundaries must map boundary names to their settings");
  YAML::Node rbc;
  for (auto it = bc.begin(); it != bc.end(); ++it) {
    const std::string bname = scalar_text(it->first, c.file, "a boundary name");
    const auto bi = c.spec.boundary_index(bname);
    if (!bi) {
      std::vector<std::string> names;
      for (const auto& b : c.spec.boundaries) names.push_back(b.name);
      fail_at(c, it->first, fmt::format("{}.boundaries: no boundary named '{}'; the boundaries are: {}", ctx, bname,
                                        names.empty() ? "(none)" : join(names)));
    }
    const BoundarySpec& b = c.spec.boundaries[*bi];
    const LoadedPlugin& lp = c.registry.find(PluginKind::Boundary, b.type);
    Params cp = validate(it->second, lp.info.controls, c.file, fmt::format("{}.boundaries.{} ({})", ctx, bname, b.type));
    rbc[bname] = resolved(cp);
    st.controls.emplace_back(*bi, std::move(cp));
  }
  rs["boundaries"] = rbc;
}

// A stage that strains drives the top platen at a speed of its own: the
// setting is validated here, once, against the platen's plugin.
void top_drive(const Context& c, const std::string& ctx, StageSpec& st) {
  if (st.axial_strain_rate == 0 && st.inertial_number == 0) return;
  const BoundarySpec& top = c.spec.boundaries[c.spec.specimen.top];
  const LoadedPlugin& lp = c.registry.find(PluginKind::Boundary, top.type);
  YAML::Node drive;
  drive["mode"] = "velocity";
  drive["velocity"] = 0.0;
  st.top_drive = validate(drive, lp.info.controls, c.file, ctx + " (shear)");
}

StageSpec stage(const Context& c, const YAML::Node& node, const std::string& ctx, YAML::Node& rs) {
  StageSpec st{};
  const Params sp = validate(node, sections::stage(), c.file, ctx);
  st.name = sp.string("name");
  rs = resolved(sp);
  if (sp.given("gravity")) {
    YAML::Node wrap;
    wrap["gravity"] = yaml_of(sp, "gravity");
    const auto gv = validate(wrap, sections::stage_gravity(), c.file, ctx).quantities("gravity");
    st.gravity = Vec3(gv[0], gv[1], gv[2]);
    rs["gravity"] = std::vector<double>(gv.begin(), gv.end());
  }
  const Params stop_params = stop(c, sp, ctx, st);
  st.friction = sp.quantity("friction");
  const std::string breakage = sp.string("breakage");
  st.breakage = breakage == "on" ? StageBreakage::On : breakage == "off" ? StageBreakage::Off : StageBreakage::Auto;
  st.local_damping = sp.quantity("local_damping");
  st.wall_friction = sp.quantity("wall_friction");
  if (st.local_damping >= 1) sp.fail("local_damping", "local damping must be below 1");
  st.axial_strain_rate = sp.quantity("axial_strain_rate");
  st.inertial_number = sp.quantity("inertial_number");
  if (st.axial_strain_rate != 0 && st.inertial_number != 0)
    sp.fail("inertial_number", "give axial_strain_rate or inertial_number, not both");
  // A stage that ends on axial strain shears; without a rate it does so quasi-statically, I = 1e-3.
  if (st.stop_axial_strain > 0 && st.axial_strain_rate == 0 && st.inertial_number == 0) {
    st.inertial_number = 1e-3;
    rs["inertial_number"] = st.inertial_number;
  }
  if (sp.given("grow")) {
    const Params gp = validate(yaml_of(sp, "grow"), sections::grow(), c.file, ctx + ".grow");
    st.grow_void_ratio = gp.quantity("void_ratio");
    st.grow_steps = static_cast<std::uint64_t>(gp.integer("steps"));
    rs["grow"] = resolved(gp);
  }
  if ((st.grow_void_ratio > 0 || st.stop_axial_strain > 0 || st.axial_strain_rate != 0 || st.inertial_number > 0) &&
      !c.spec.specimen.given)
    throw ConfigError(sp.map_location(),
                      ctx + " grows, shears or stops on strain: the run needs a `specimen: {bottom, top, lateral}` section");
  if (st.max_time == 0 && st.max_steps == 0)
    throw ConfigError(stop_params.map_location(),
                      ctx + ".stop needs a `time` or `steps` limit (settled alone could run forever)");
  YAML::Node rstop = resolved(stop_params);
  settled(c, stop_params, ctx, st, rstop);
  rs["stop"] = rstop;
  const Params so = sub(c, sp, "output", sections::stage_output(), ctx + ".output");
  st.output_every = so.quantity("every");
  st.vtk_every = so.quantity("vtk_every");
  rs["output"] = resolved(so);
  controls(c, sp, ctx, st, rs);
  top_drive(c, ctx, st);
  return st;
}

}  // namespace

void protocol(const Context& c, const Params& top) {
  const YAML::Node pl = yaml_of(top, "protocol");
  if (!pl.IsSequence() || pl.size() == 0) fail_at(c, pl, "protocol must be a non-empty list of stages");
  YAML::Node res_p(YAML::NodeType::Sequence);
  for (std::size_t k = 0; k < pl.size(); ++k) {
    YAML::Node rs;
    c.spec.stages.push_back(stage(c, pl[k], fmt::format("protocol[{}]", k), rs));
    res_p.push_back(rs);
  }
  c.resolved["protocol"] = res_p;
  // Stage settings are checked by the plugins themselves, on throwaway
  // instances, so `check` finds what `run` would (a servo without a stress, ...).
  for (std::size_t bi = 0; bi < c.spec.boundaries.size(); ++bi) {
    auto probe = c.registry.make_boundary(c.spec.boundaries[bi].type, c.spec.boundaries[bi].params);
    for (const auto& st : c.spec.stages)
      for (const auto& [k, ctl] : st.controls)
        if (k == bi) probe->control(ctl);
  }
}

}  // namespace frmdem::load
