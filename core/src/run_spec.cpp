// Parsing and validating a run file against the kernel's and the plugins' declarations.
#include <frmdem/generate.hpp>
#include <frmdem/io.hpp>
#include <frmdem/random.hpp>
#include <frmdem/run.hpp>

#include "run_voids.hpp"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <cstdlib>

namespace frmdem {

using namespace config;
namespace fs = std::filesystem;

const std::vector<ParamSpec>& top_level_spec() {
  static const std::vector<ParamSpec> spec = {
      string("name", "", "run name (default: the file name without extension)"),
      integer("seed", "1", "seed of every random stream (specimen generation)"),
      integer("threads", "0", "OpenMP threads (0: all cores); results are identical for any count"),
      node("plugin_path", false, "extra folders searched for plugin libraries, before FRMDEM_PLUGIN_PATH"),
      node("material", false, "particle material: density, moduli, friction, restitution, damping"),
      vector3("gravity", "m/s^2", "[0, 0, -9.81]", "gravitational acceleration"),
      node("time_step", false, "time-step settings"),
      node("neighbor", false, "neighbour search settings"),
      node("domain", false, "box outside which a particle stops the run (default: around the initial state)"),
      node("particles", true, "where the particles come from: `from` a packing file or `generate`"),
      node("boundaries", false, "list of boundaries, each with a name and a plugin `type`"),
      node("specimen", false, "which boundaries enclose the specimen: bottom, top (platens) and lateral"),
      node("breakage", false, "particle breakage: a `criterion` and a fragment `layout`, each with a plugin `type`"),
      node("protocol", true, "list of stages run in order"),
      node("output", false, "what the run folder gets"),
  };
  return spec;
}

namespace {

const std::vector<ParamSpec>& material_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("density", "kg/m^3", "2790 kg/m^3", "solid density"),
        quantity("shear_modulus", "Pa", "0.08 GPa", "shear modulus G of the Hertz-Mindlin law"),
        quantity("poisson_ratio", "", "0.3", "Poisson's ratio"),
        quantity("friction", "", "0.57", "particle-particle Coulomb friction coefficient"),
        quantity("restitution", "", "0.5", "normal coefficient of restitution (1: elastic)"),
        quantity("rolling_friction", "", "0", "rolling resistance coefficient (0: off)"),
        quantity("local_damping", "", "0", "Cundall local non-viscous damping (0: off; quasi-static work)"),
    };
    v[0].min = 1e-300; v[1].min = 1e-300; v[2].min = -1; v[2].max = 0.5; v[3].min = 0;
    v[4].min = 1e-6; v[4].max = 1; v[5].min = 0; v[6].min = 0; v[6].max = 0.99;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& time_step_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("safety", "", "0.2", "fraction of the Rayleigh step at the smallest radius"),
        quantity("fixed", "s", "0", "a fixed step instead (0: Rayleigh x safety)"),
    };
    v[0].min = 1e-6; v[0].max = 1; v[1].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& neighbor_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("skin", "m", "0", "Verlet skin (0: 0.2 x the smallest radius)"),
        integer("sort_every", "50", "re-sort particles for memory locality every this many rebuilds (0: never)"),
    };
    v[0].min = 0; v[1].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& domain_spec() {
  static const std::vector<ParamSpec> s = {
      vector3("lo", "m", std::nullopt, "lower corner"),
      vector3("hi", "m", std::nullopt, "upper corner"),
  };
  return s;
}

const std::vector<ParamSpec>& particles_spec() {
  static const std::vector<ParamSpec> s = {
      string("from", "", "packing file to start from (packing.csv of an earlier run, or x y z r .xyzr)"),
      node("generate", false, "generate a specimen: count, grading, region"),
  };
  return s;
}

const std::vector<ParamSpec>& generate_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        integer("count", std::nullopt, "number of spheres"),
        node("grading", true, "grading curve: `sizes` (sieve sizes) and `passing` (percent passing by mass)"),
        node("region", true, "where to place them: shape cylinder (center, radius, z_min, z_max) or box (lo, hi)"),
        integer("attempts", "200", "placement tries per sphere before giving up"),
        quantity("scale", "", "1", "place at this fraction of the drawn diameters (then `grow` in a stage)"),
    };
    v[0].min = 1; v[3].min = 1; v[4].min = 0.05; v[4].max = 1;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& grading_spec() {
  static const std::vector<ParamSpec> s = {
      quantity_list("sizes", "m", std::nullopt, "sieve sizes, ascending"),
      quantity_list("passing", "", std::nullopt, "percent passing by mass at each size (\"30 %\" or 0.3)"),
  };
  return s;
}

const std::vector<ParamSpec>& region_spec() {
  static const std::vector<ParamSpec> s = {
      choice("shape", {"cylinder", "box"}, "cylinder", "region shape"),
      vector3("center", "m", "[0, 0, 0]", "cylinder: a point of the vertical axis"),
      quantity("radius", "m", "0", "cylinder radius"),
      quantity("z_min", "m", "0", "cylinder bottom"),
      quantity("z_max", "m", "0", "cylinder top"),
      vector3("lo", "m", "[0, 0, 0]", "box lower corner"),
      vector3("hi", "m", "[0, 0, 0]", "box upper corner"),
  };
  return s;
}

const std::vector<ParamSpec>& stage_spec() {
  static const std::vector<ParamSpec> s = {
      string("name", std::nullopt, "stage name (timeseries `stage` column, VTK file names)"),
      node("boundaries", false, "per-boundary settings for this stage: {boundary name: {mode: ..., ...}}"),
      node("stop", true, "when the stage ends: time and/or steps, optionally `settled`"),
      node("output", false, "output intervals of this stage"),
      node("gravity", false, "gravity during this stage, [x, y, z] in m/s^2 (default: the run's)"),
      quantity("friction", "", "-1", "particle friction during this stage (negative: the material's)"),
      choice("breakage", {"auto", "on", "off"}, "auto",
             "particles break during this stage (auto: yes, except in stages that grow the radii)"),
      quantity("local_damping", "", "-1", "local damping during this stage (negative: the material's)"),
      quantity("wall_friction", "", "-1", "friction of every boundary during this stage (negative: each one's own)"),
      node("grow", false, "grow all radii to a void ratio of the specimen: {void_ratio, steps}"),
      quantity("axial_strain_rate", "1/s", "0", "the top platen compresses the specimen at this rate (shear)"),
      quantity("inertial_number", "", "0", "choose the axial strain rate from I = rate d50 sqrt(rho / sigma_3); 1e-3 when the stage stops on axial strain and no rate is given"),
  };
  return s;
}

const std::vector<ParamSpec>& stop_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("time", "s", "0", "stage duration limit (simulated time)"),
        integer("steps", "0", "stage step limit"),
        quantity("axial_strain", "", "0", "end the stage at this axial strain of the specimen (\"30 %\")"),
        node("settled", false, "end early once settled: kinetic_energy (per particle), unbalanced_force, after"),
        integer("breakage_events", "0", "end the stage once this many particles have broken in it (0: no)"),
    };
    v[0].min = 0; v[1].min = 0; v[4].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& settled_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("kinetic_energy", "J", "0", "mean kinetic energy per particle below this (0: not checked)"),
        quantity("unbalanced_force", "", "0", "unbalanced force ratio below this (0: not checked)"),
        quantity("after", "s", "0", "start checking after this much stage time"),
        quantity("stress", "", "0", "every servo-controlled boundary within this relative error of its target"),
    };
    v[0].min = 0; v[1].min = 0; v[2].min = 0; v[3].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& stage_output_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("every", "s", "0", "simulated time between timeseries rows (0: 1/100 of the stage's time or step limit)"),
        quantity("vtk_every", "s", "0", "simulated time between VTK frames (0: stage end only)"),
    };
    v[0].min = 0; v[1].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& output_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        boolean("vtk", "true", "write VTK particle and wall files with .pvd series"),
        boolean("force_chains", "false", "also write each VTK frame's contacts as lines with their forces"),
        node("section", false,
             "also write each VTK frame's displacement and velocity coarse-grained on the central x-z section: "
             "true or {spacing, width}"),
        quantity("progress_every", "s", "2 s", "wall-clock seconds between progress lines"),
        integer("health_every", "100", "steps between checks for NaN, escaped particles and absurd overlaps"),
        quantity("max_overlap", "", "0.5", "overlap, as a fraction of the smaller radius, that stops the run"),
        node("voids", false, "void fields with OpenVDB (level set, porosity, pore distance): {every, voxel, cell, ...}"),
        quantity("checkpoint_every", "s", "0",
                 "wall-clock seconds between checkpoints a run can be resumed from (frmdem run --resume); 0: only "
                 "on Ctrl-C or SIGTERM"),
    };
    v[3].min = 0; v[4].min = 1; v[5].min = 0.01; v[5].max = 1; v[7].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& section_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("spacing", "m", "0", "distance between grid samples (0: the mean particle diameter)"),
        quantity("width", "m", "0", "coarse-graining width: support radius of the linear-hat weight "
                                   "(0: twice the mean particle diameter)"),
    };
    v[0].min = 0; v[1].min = 0;
    return v;
  }();
  return s;
}

const std::vector<ParamSpec>& voids_spec() {
  static const std::vector<ParamSpec> s = [] {
    std::vector<ParamSpec> v = {
        quantity("every", "s", "0", "simulated time between void fields, from each stage start (0: stage ends only)"),
        quantity("voxel", "m", "0", "voxel edge (0: the smallest diameter at that output / 5)"),
        quantity("cell", "m", "0", "edge of the cells of the porosity field (0: twice the largest diameter)"),
        integer("bins", "50", "bins of the pore-distance histogram"),
        integer("min_pore_voxels", "8", "void components of fewer voxels are specks, not pores"),
        node("region", false, "where voids count: shape box (lo, hi) or cylinder (center, radius, z_min, z_max); "
                              "default the particles' bounding box shrunk by the largest radius"),
    };
    v[0].min = 0; v[1].min = 0; v[2].min = 0; v[3].min = 1; v[3].max = 100000; v[4].min = 1;
    return v;
  }();
  return s;
}

// One declaration per region shape: validate() then rejects the other
// shape's keys as unknown and names the missing ones.
const std::vector<ParamSpec>& voids_region_spec(const std::string& shape) {
  static const std::vector<ParamSpec> box = {
      choice("shape", {"box", "cylinder"}, std::nullopt, "region shape"),
      vector3("lo", "m", std::nullopt, "box lower corner"),
      vector3("hi", "m", std::nullopt, "box upper corner"),
  };
  static const std::vector<ParamSpec> cylinder = {
      choice("shape", {"box", "cylinder"}, std::nullopt, "region shape"),
      vector3("center", "m", "[0, 0, 0]", "cylinder: a point of the vertical axis (x and y are used)"),
      quantity("radius", "m", std::nullopt, "cylinder radius"),
      quantity("z_min", "m", std::nullopt, "cylinder bottom"),
      quantity("z_max", "m", std::nullopt, "cylinder top"),
  };
  return shape == "box" ? box : cylinder;
}

Params sub(const Params& parent, const std::string& key, const std::vector<ParamSpec>& spec, const std::string& file,
           const std::string& context) {
  if (parent.given(key)) return validate(parent.node(key), spec, file, context);
  return validate(YAML::Node(YAML::NodeType::Map), spec, file, context);
}

[[noreturn]] void fail_at(const YAML::Node& n, const std::string& file, const std::string& msg) {
  throw ConfigError(location_of(n, file), msg);
}

}  // namespace

std::vector<fs::path> plugin_search_path(const fs::path& file) {
  std::vector<fs::path> extra;
  try {
    YAML::Node root = load_file(file.string());
    if (root.IsMap() && root["plugin_path"]) {
      const YAML::Node pp = root["plugin_path"];
      auto add = [&](const YAML::Node& n) {
        fs::path p = scalar_text(n, file.string(), "a plugin_path entry");
        if (p.is_relative()) p = file.parent_path() / p;
        extra.push_back(p);
      };
      if (pp.IsSequence()) for (const auto& n : pp) add(n);
      else if (pp.IsScalar()) add(pp);
      else fail_at(pp, file.string(), "plugin_path must be a folder or a list of folders");
    }
  } catch (const YAML::Exception&) {
    // Reported with its location by the full validation.
  } catch (const ConfigError&) {
  }
  return PluginRegistry::default_search_path(extra);
}

RunSpec load_run_spec(const fs::path& file, PluginRegistry& registry) {
  const std::string fname = file.string();
  YAML::Node root = load_file(fname);
  require_map_root(root, fname, "a run file must be a YAML map with keys: particles, protocol, ...");
  RunSpec spec;
  spec.file = file;
  Params top = validate(root, top_level_spec(), fname, "the run file");
  spec.name = top.given("name") ? top.string("name") : file.stem().string();
  if (top.given("plugin_path")) {
    const YAML::Node pp = top.node("plugin_path");
    std::vector<YAML::Node> entries;
    if (pp.IsScalar()) entries.push_back(pp);
    else if (pp.IsSequence()) for (const auto& n : pp) entries.push_back(n);
    else fail_at(pp, fname, "plugin_path must be a folder or a list of folders");
    for (const auto& n : entries) {
      if (!n.IsScalar()) fail_at(n, fname, "plugin_path entries must be folder names");
      fs::path d = n.as<std::string>();
      if (d.is_relative()) d = file.parent_path() / d;
      if (!fs::is_directory(d)) fail_at(n, fname, "plugin folder '" + d.string() + "' does not exist");
    }
  }
  spec.seed = static_cast<std::uint64_t>(top.integer("seed"));
  const long long threads = top.integer("threads");
  if (threads < 0) top.fail("threads", "threads must be 0 (all cores) or positive");
  spec.threads = threads == 0 ? omp_get_num_procs() : static_cast<int>(threads);

  Params mat = sub(top, "material", material_spec(), fname, "material");
  Material& m = spec.kernel.material;
  m.density = mat.quantity("density");
  m.shear_modulus = mat.quantity("shear_modulus");
  m.poisson = mat.quantity("poisson_ratio");
  m.friction = mat.quantity("friction");
  m.restitution = mat.quantity("restitution");
  m.rolling_friction = mat.quantity("rolling_friction");
  m.local_damping = mat.quantity("local_damping");
  const auto g = top.quantities("gravity");
  spec.kernel.gravity = Vec3(g[0], g[1], g[2]);
  Params ts = sub(top, "time_step", time_step_spec(), fname, "time_step");
  spec.kernel.dt_safety = ts.quantity("safety");
  spec.kernel.dt_fixed = ts.quantity("fixed");
  Params nb = sub(top, "neighbor", neighbor_spec(), fname, "neighbor");
  spec.kernel.skin = nb.quantity("skin");
  spec.kernel.sort_every = static_cast<int>(nb.integer("sort_every"));
  spec.kernel.threads = spec.threads;
  YAML::Node resolved;
  resolved["name"] = spec.name;
  resolved["seed"] = spec.seed;
  resolved["threads"] = spec.threads;
  resolved["material"] = mat.resolved();
  resolved["gravity"] = std::vector<double>(g.begin(), g.end());
  resolved["time_step"] = ts.resolved();
  resolved["neighbor"] = nb.resolved();
  if (top.given("domain")) {
    Params dom = validate(top.node("domain"), domain_spec(), fname, "domain");
    spec.domain_given = true;
    const auto lo = dom.quantities("lo"), hi = dom.quantities("hi");
    spec.kernel.domain_lo = Vec3(lo[0], lo[1], lo[2]);
    spec.kernel.domain_hi = Vec3(hi[0], hi[1], hi[2]);
    if ((spec.kernel.domain_hi.array() <= spec.kernel.domain_lo.array()).any())
      dom.fail("hi", "the domain's upper corner must be above its lower corner in x, y and z");
    resolved["domain"] = dom.resolved();
  }

  // Particles: exactly one source.
  spec.particles = sub(top, "particles", particles_spec(), fname, "particles");
  const bool from = spec.particles.given("from"), gen = spec.particles.given("generate");
  if (from == gen)
    throw ConfigError(top.where("particles"),
                      "particles needs exactly one of `from: <packing file>` or `generate: {...}`");
  YAML::Node rp = spec.particles.resolved();
  if (from) {
    fs::path pf = spec.particles.string("from");
    fs::path found = pf;
    if (pf.is_relative() && !fs::exists(pf) && fs::exists(file.parent_path() / pf)) found = file.parent_path() / pf;
    if (!fs::exists(found))
      spec.particles.fail("from", "packing file '" + pf.string() + "' not found (looked in the current folder and "
                                  "next to the run file)");
    rp["from"] = fs::absolute(found).lexically_normal().string();
  } else {
    const YAML::Node gn = spec.particles.node("generate");
    Params gp = validate(gn, generate_spec(), fname, "particles.generate");
    Params gr = validate(gp.node("grading"), grading_spec(), fname, "particles.generate.grading");
    Grading grading{gr.quantities("sizes"), gr.quantities("passing")};
    try {
      grading.check();
    } catch (const std::invalid_argument& e) {
      gr.fail("passing", e.what());
    }
    Params rg = validate(gp.node("region"), region_spec(), fname, "particles.generate.region");
    if (rg.string("shape") == "cylinder" && (rg.quantity("radius") <= 0 || rg.quantity("z_max") <= rg.quantity("z_min")))
      throw ConfigError(rg.map_location(), "a cylinder region needs radius > 0 and z_max > z_min");
    if (rg.string("shape") == "box") {
      const auto lo = rg.quantities("lo"), hi = rg.quantities("hi");
      if (!(hi[0] > lo[0] && hi[1] > lo[1] && hi[2] > lo[2]))
        throw ConfigError(rg.map_location(), "a box region needs hi above lo in x, y and z");
    }
    YAML::Node rg_res = gp.resolved();
    rg_res["grading"] = gr.resolved();
    rg_res["region"] = rg.resolved();
    rp["generate"] = rg_res;
  }
  resolved["particles"] = rp;

  // Boundaries: a list of {name, type, plugin params}.
  YAML::Node res_b(YAML::NodeType::Sequence);
  if (top.given("boundaries")) {
    const YAML::Node bl = top.node("boundaries");
    if (!bl.IsSequence()) fail_at(bl, fname, "boundaries must be a list of maps, each with `name` and `type`");
    for (std::size_t k = 0; k < bl.size(); ++k) {
      const YAML::Node b = bl[k];
      const std::string ctx = fmt::format("boundaries[{}]", k);
      if (!b.IsMap()) fail_at(b, fname, ctx + " must be a map with `name`, `type` and the plugin's parameters");
      if (!b["type"]) fail_at(b, fname, "missing required key 'type' in " + ctx + " (the boundary plugin's name)");
      if (!b["name"]) fail_at(b, fname, "missing required key 'name' in " + ctx + " (used by stages and outputs)");
      const std::string type = scalar_text(b["type"], fname, ctx + ".type");
      const std::string name = scalar_text(b["name"], fname, ctx + ".name");
      const LoadedPlugin* lp = nullptr;
      try {
        lp = &registry.find(PluginKind::Boundary, type);
      } catch (const PluginError& e) {
        fail_at(b["type"], fname, e.what());
      }
      if (std::find(spec.boundary_names.begin(), spec.boundary_names.end(), name) != spec.boundary_names.end())
        fail_at(b["name"], fname, "duplicate boundary name '" + name + "'");
      Params bp = validate(b, lp->info.params, fname, fmt::format("{} ({})", ctx, type), {"name", "type"});
      spec.boundary_names.push_back(name);
      spec.boundary_types.push_back(type);
      spec.boundary_params.push_back(bp);
      YAML::Node rb = bp.resolved();
      rb["name"] = name;
      rb["type"] = type;
      res_b.push_back(rb);
    }
  }
  resolved["boundaries"] = res_b;

  // Breakage: {criterion: {type, ...}, layout: {type, ...}}.
  if (top.given("breakage")) {
    static const std::vector<ParamSpec> bspec = {
        node("criterion", true, "breakage criterion plugin: {type: max_contact_force, ...}"),
        node("layout", true, "fragment layout plugin: {type: dfm | expansion | overlap | mass_scaled, ...}"),
        quantity("min_age", "s", "0", "a daughter may break only this long after its creation (0: at once)"),
        integer("max_particles", "0",
                "stop the run (a breakage cascade) above this many particles; 0: 50 x the initial count"),
        choice("engulfed", {"remove", "keep"}, "remove",
               "a fragment pressed past its centre into a grain or a wall: removed as fines, or kept"),
    };
    Params bk = validate(top.node("breakage"), bspec, fname, "breakage");
    YAML::Node rbk;
    auto plugin = [&](const char* key, PluginKind kind, std::string& type, Params& params) {
      const YAML::Node n = bk.node(key);
      const std::string ctx = std::string("breakage.") + key;
      if (!n.IsMap()) fail_at(n, fname, ctx + " must be a map with the plugin's `type` and its parameters");
      if (!n["type"]) fail_at(n, fname, "missing required key 'type' in " + ctx + " (the plugin's name)");
      type = scalar_text(n["type"], fname, ctx + ".type");
      const LoadedPlugin* lp = nullptr;
      try {
        lp = &registry.find(kind, type);
      } catch (const PluginError& e) {
        fail_at(n["type"], fname, e.what());
      }
      params = validate(n, lp->info.params, fname, fmt::format("{} ({})", ctx, type), {"type"});
      YAML::Node r = params.resolved();
      r["type"] = type;
      rbk[key] = r;
    };
    plugin("criterion", PluginKind::Criterion, spec.criterion_type, spec.criterion_params);
    plugin("layout", PluginKind::Layout, spec.layout_type, spec.layout_params);
    spec.breakage_min_age = bk.quantity("min_age");
    spec.breakage_max_particles = static_cast<std::size_t>(bk.integer("max_particles"));
    if (spec.breakage_min_age < 0) bk.fail("min_age", "min_age must be >= 0");
    if (bk.integer("max_particles") < 0) bk.fail("max_particles", "max_particles must be >= 0");
    rbk["min_age"] = spec.breakage_min_age;
    rbk["max_particles"] = spec.breakage_max_particles;
    spec.breakage_remove_engulfed = bk.string("engulfed") == "remove";
    rbk["engulfed"] = bk.string("engulfed");
    resolved["breakage"] = rbk;
  }
  if (top.given("specimen")) {
    static const std::vector<ParamSpec> sp = {
        string("bottom", std::nullopt, "bottom platen (boundary name)"),
        string("top", std::nullopt, "top platen, the one that moves in shear"),
        string("lateral", std::nullopt, "lateral boundary: cylinder, servo_cylinder or membrane"),
    };
    Params sm = validate(top.node("specimen"), sp, fname, "specimen");
    auto index_of = [&](const char* key) {
      const std::string n = sm.string(key);
      auto it = std::find(spec.boundary_names.begin(), spec.boundary_names.end(), n);
      if (it == spec.boundary_names.end()) sm.fail(key, "no boundary named '" + n + "'");
      return static_cast<std::size_t>(it - spec.boundary_names.begin());
    };
    spec.specimen.given = true;
    spec.specimen.bottom = index_of("bottom");
    spec.specimen.top = index_of("top");
    spec.specimen.lateral = index_of("lateral");
    resolved["specimen"] = sm.resolved();
  }

  // Protocol stages.
  const YAML::Node pl = top.node("protocol");
  if (!pl.IsSequence() || pl.size() == 0) fail_at(pl, fname, "protocol must be a non-empty list of stages");
  YAML::Node res_p(YAML::NodeType::Sequence);
  for (std::size_t k = 0; k < pl.size(); ++k) {
    const std::string ctx = fmt::format("protocol[{}]", k);
    StageSpec st;
    st.params = validate(pl[k], stage_spec(), fname, ctx);
    st.name = st.params.string("name");
    YAML::Node rs = st.params.resolved();
    if (st.params.given("gravity")) {
      YAML::Node wrap;
      wrap["gravity"] = st.params.node("gravity");
      Params gp = validate(wrap, {vector3("gravity", "m/s^2", std::nullopt, "stage gravity")}, fname, ctx);
      const auto gv = gp.quantities("gravity");
      st.gravity = Vec3(gv[0], gv[1], gv[2]);
      st.has_gravity = true;
      rs["gravity"] = std::vector<double>(gv.begin(), gv.end());
    }
    Params stop = validate(st.params.node("stop"), stop_spec(), fname, ctx + ".stop");
    st.max_time = stop.quantity("time");
    st.max_steps = static_cast<std::uint64_t>(stop.integer("steps"));
    st.stop_axial_strain = stop.quantity("axial_strain");
    st.stop_breakage_events = static_cast<std::uint64_t>(stop.integer("breakage_events"));
    st.friction = st.params.quantity("friction");
    st.breakage = st.params.string("breakage");
    st.local_damping = st.params.quantity("local_damping");
    st.wall_friction = st.params.quantity("wall_friction");
    if (st.local_damping >= 1) st.params.fail("local_damping", "local damping must be below 1");
    st.axial_strain_rate = st.params.quantity("axial_strain_rate");
    st.inertial_number = st.params.quantity("inertial_number");
    if (st.axial_strain_rate != 0 && st.inertial_number != 0)
      st.params.fail("inertial_number", "give axial_strain_rate or inertial_number, not both");
    // A stage that ends on axial strain shears; without a rate it does so quasi-statically, I = 1e-3.
    if (st.stop_axial_strain > 0 && st.axial_strain_rate == 0 && st.inertial_number == 0) {
      st.inertial_number = 1e-3;
      rs["inertial_number"] = st.inertial_number;
    }
    if (st.params.given("grow")) {
      static const std::vector<ParamSpec> grow_spec = [] {
        std::vector<ParamSpec> v = {quantity("void_ratio", "", std::nullopt, "target void ratio of the specimen"),
                                    integer("steps", "20000", "steps over which the radii grow")};
        v[0].min = 0.01; v[1].min = 1;
        return v;
      }();
      Params gp = validate(st.params.node("grow"), grow_spec, fname, ctx + ".grow");
      st.grow_void_ratio = gp.quantity("void_ratio");
      st.grow_steps = static_cast<std::uint64_t>(gp.integer("steps"));
      rs["grow"] = gp.resolved();
    }
    if ((st.grow_void_ratio > 0 || st.stop_axial_strain > 0 || st.axial_strain_rate != 0 || st.inertial_number > 0) &&
        !top.given("specimen"))
      throw ConfigError(st.params.map_location(), ctx + " grows, shears or stops on strain: the run needs a "
                                                  "`specimen: {bottom, top, lateral}` section");
    if (st.max_time == 0 && st.max_steps == 0)
      throw ConfigError(stop.map_location(), ctx + ".stop needs a `time` or `steps` limit (settled alone could run "
                                                   "forever)");
    YAML::Node rstop = stop.resolved();
    if (stop.given("settled")) {
      Params se = validate(stop.node("settled"), settled_spec(), fname, ctx + ".stop.settled");
      st.settle_ke = se.quantity("kinetic_energy");
      st.settle_unbalanced = se.quantity("unbalanced_force");
      st.settle_after = se.quantity("after");
      st.settle_stress = se.quantity("stress");
      if (st.settle_ke == 0 && st.settle_unbalanced == 0 && st.settle_stress == 0)
        throw ConfigError(se.map_location(), "settled needs kinetic_energy, unbalanced_force and/or stress");
      rstop["settled"] = se.resolved();
    }
    rs["stop"] = rstop;
    Params so = st.params.given("output") ? validate(st.params.node("output"), stage_output_spec(), fname, ctx + ".output")
                                          : validate(YAML::Node(YAML::NodeType::Map), stage_output_spec(), fname, ctx + ".output");
    st.output_every = so.quantity("every");
    st.vtk_every = so.quantity("vtk_every");
    rs["output"] = so.resolved();
    if (st.params.given("boundaries")) {
      const YAML::Node bc = st.params.node("boundaries");
      if (!bc.IsMap()) fail_at(bc, fname, ctx + ".boundaries must map boundary names to their settings");
      YAML::Node rbc;
      for (auto it = bc.begin(); it != bc.end(); ++it) {
        const std::string bname = scalar_text(it->first, fname, "a boundary name");
        auto pos = std::find(spec.boundary_names.begin(), spec.boundary_names.end(), bname);
        if (pos == spec.boundary_names.end()) {
          std::string names;
          for (const auto& n : spec.boundary_names) names += (names.empty() ? "" : ", ") + n;
          fail_at(it->first, fname, fmt::format("{}.boundaries: no boundary named '{}'; the boundaries are: {}", ctx,
                                                bname, names.empty() ? "(none)" : names));
        }
        const std::size_t bi = pos - spec.boundary_names.begin();
        const LoadedPlugin& lp = registry.find(PluginKind::Boundary, spec.boundary_types[bi]);
        Params cp = validate(it->second, lp.info.controls, fname,
                             fmt::format("{}.boundaries.{} ({})", ctx, bname, spec.boundary_types[bi]));
        st.controls.emplace_back(bi, cp);
        rbc[bname] = cp.resolved();
      }
      rs["boundaries"] = rbc;
    }
    spec.stages.push_back(std::move(st));
    res_p.push_back(rs);
  }
  resolved["protocol"] = res_p;
  // Stage settings are checked by the plugins themselves, on throwaway
  // instances, so `check` finds what `run` would (a servo without a stress, ...).
  for (std::size_t bi = 0; bi < spec.boundary_names.size(); ++bi) {
    auto probe = registry.make_boundary(spec.boundary_types[bi], spec.boundary_params[bi]);
    for (const auto& st : spec.stages)
      for (const auto& [k, ctl] : st.controls)
        if (k == bi) probe->control(ctl);
  }
  spec.output = sub(top, "output", output_spec(), fname, "output");
  resolved["output"] = spec.output.resolved();
  spec.force_chains = spec.output.boolean("force_chains");
  if (spec.output.given("section")) {
    const YAML::Node sn = spec.output.node("section");
    if (sn.IsMap()) {
      const Params sp = validate(sn, section_spec(), fname, "output.section");
      spec.section = true;
      spec.section_spacing = sp.quantity("spacing");
      spec.section_width = sp.quantity("width");
      resolved["output"]["section"] = sp.resolved();
    } else {
      bool on = false;
      if (!sn.IsScalar() || !YAML::convert<bool>::decode(sn, on))
        fail_at(sn, fname, "output.section must be true, false or a map {spacing, width}");
      spec.section = on;
      if (on) resolved["output"]["section"] = validate(YAML::Node(YAML::NodeType::Map), section_spec(), fname,
                                                       "output.section").resolved();
    }
  }
  if (!spec.section) resolved["output"]["section"] = false;
  // Frames are written only with vtk: a field asked for without them would silently be missing.
  if (!spec.output.boolean("vtk")) {
    if (spec.force_chains) spec.output.fail("force_chains", "force_chains needs `vtk: true` (it is written with each VTK frame)");
    if (spec.section) spec.output.fail("section", "section needs `vtk: true` (it is written with each VTK frame)");
  }
  if (spec.output.given("voids")) {
    spec.voids = validate(spec.output.node("voids"), voids_spec(), fname, "output.voids");
    YAML::Node rv = spec.voids.resolved();
    if (spec.voids.given("region")) {
      const YAML::Node rn = spec.voids.node("region");
      if (!rn.IsMap()) fail_at(rn, fname, "output.voids.region must be a map: {shape: box, lo, hi} or {shape: cylinder, "
                                          "center, radius, z_min, z_max}");
      if (!rn["shape"]) fail_at(rn, fname, "missing required key 'shape' in output.voids.region (box or cylinder)");
      const std::string shape = scalar_text(rn["shape"], fname, "output.voids.region.shape");
      if (shape != "box" && shape != "cylinder")
        fail_at(rn["shape"], fname, "output.voids.region shape must be box or cylinder, got '" + shape + "'");
      Params rg = validate(rn, voids_region_spec(shape), fname, "output.voids.region (" + shape + ")");
      if (shape == "box") {
        const auto lo = rg.quantities("lo"), hi = rg.quantities("hi");
        if (!(hi[0] > lo[0] && hi[1] > lo[1] && hi[2] > lo[2]))
          fail_at(rn, fname, "a box region needs hi above lo in x, y and z");
      } else if (!(rg.quantity("radius") > 0) || !(rg.quantity("z_max") > rg.quantity("z_min"))) {
        fail_at(rn, fname, "a cylinder region needs radius > 0 and z_max > z_min");
      }
      rv["region"] = rg.resolved();
      spec.voids_region = rg;
    }
    resolved["output"]["voids"] = rv;
  }
  spec.resolved = resolved;
  return spec;
}

std::pair<voids::Region, voids::Options> voids_setup(const RunSpec& spec) {
  voids::Region region;
  voids::Options options;
  options.voxel = spec.voids.quantity("voxel");
  options.cell = spec.voids.quantity("cell");
  options.bins = static_cast<int>(spec.voids.integer("bins"));
  options.min_component_voxels = static_cast<std::uint64_t>(spec.voids.integer("min_pore_voxels"));
  if (spec.voids.given("region")) {
    const Params& rg = spec.voids_region;
    auto v3 = [&](const char* k) {
      const auto x = rg.quantities(k);
      return Vec3(x[0], x[1], x[2]);
    };
    if (rg.string("shape") == "box") {
      region.shape = voids::Region::Shape::Box;
      region.lo = v3("lo");
      region.hi = v3("hi");
    } else {
      region.shape = voids::Region::Shape::Cylinder;
      region.center = v3("center");
      region.radius = rg.quantity("radius");
      region.z_min = rg.quantity("z_min");
      region.z_max = rg.quantity("z_max");
    }
  }
  return {region, options};
}

std::unique_ptr<Simulation> build_simulation(const RunSpec& spec, PluginRegistry& registry) {
  auto sim = std::make_unique<Simulation>(spec.kernel);
  Particles& p = sim->particles;
  if (spec.particles.given("from")) {
    const std::string path = spec.resolved["particles"]["from"].as<std::string>();
    try {
      if (fs::path(path).extension() == ".xyzr") p = io::read_xyzr(path, spec.kernel.material.density);
      else p = io::read_packing(path);
    } catch (const std::exception& e) {
      spec.particles.fail("from", e.what());
    }
    for (std::size_t i = 0; i < p.size(); ++i) {
      p.density[i] = spec.kernel.material.density;
      p.update_mass(static_cast<Index>(i));
    }
  } else {
    const YAML::Node g = spec.resolved["particles"]["generate"];
    GenerateSpec gs;
    gs.count = g["count"].as<std::size_t>();
    gs.grading.sizes = g["grading"]["sizes"].as<std::vector<double>>();
    gs.grading.passing = g["grading"]["passing"].as<std::vector<double>>();
    const YAML::Node r = g["region"];
    gs.region.shape = r["shape"].as<std::string>() == "box" ? Region::Shape::Box : Region::Shape::Cylinder;
    const auto c = r["center"].as<std::vector<double>>();
    gs.region.center = Vec3(c[0], c[1], c[2]);
    gs.region.radius = r["radius"].as<double>();
    gs.region.z_min = r["z_min"].as<double>();
    gs.region.z_max = r["z_max"].as<double>();
    const auto lo = r["lo"].as<std::vector<double>>(), hi = r["hi"].as<std::vector<double>>();
    gs.region.lo = Vec3(lo[0], lo[1], lo[2]);
    gs.region.hi = Vec3(hi[0], hi[1], hi[2]);
    gs.density = spec.kernel.material.density;
    gs.seed = spec.seed;
    gs.attempts = g["attempts"].as<int>();
    gs.scale = g["scale"].as<double>();
    try {
      generate_particles(gs, p);
    } catch (const std::exception& e) {
      throw ConfigError(spec.particles.where("generate"), e.what());
    }
  }
  if (p.empty()) throw ConfigError(spec.particles.map_location(), "the run has no particles");
  if (!spec.domain_given) {
    // Around the initial particles, generously: escaping this is never physical.
    Vec3 lo = p.pos[0], hi = p.pos[0];
    for (const auto& x : p.pos) { lo = lo.cwiseMin(x); hi = hi.cwiseMax(x); }
    const double pad = std::max((hi - lo).maxCoeff(), 20 * p.max_radius());
    sim->set_domain(lo - Vec3::Constant(pad), hi + Vec3::Constant(pad));
  }
  for (std::size_t k = 0; k < spec.boundary_names.size(); ++k)
    sim->add_boundary(spec.boundary_names[k], registry.make_boundary(spec.boundary_types[k], spec.boundary_params[k]));
  if (!spec.criterion_type.empty()) {
    BreakageSetup b;
    b.criterion = registry.make_criterion(spec.criterion_type, spec.criterion_params);
    b.layout = registry.make_layout(spec.layout_type, spec.layout_params);
    b.criterion_name = spec.criterion_type;
    b.layout_name = spec.layout_type;
    b.seed = mix64(spec.seed ^ 0x627265616b616765ULL);  // "breakage": apart from the generation streams
    b.min_age = spec.breakage_min_age;
    b.remove_engulfed = spec.breakage_remove_engulfed;
    b.max_particles = spec.breakage_max_particles > 0 ? spec.breakage_max_particles : 50 * sim->particles.size();
    sim->set_breakage(std::move(b));
  }
  if (spec.output.given("voids")) {
    // The void fields' lattice on the initial particles: an empty region or
    // an absurd voxel count fails here, before anything runs.
    const auto [region, options] = voids_setup(spec);
    try {
      const voids::Plan pl = voids::plan(p.pos, p.radius, region, options);
      if (pl.voxels() > kMaxVoidVoxels)
        throw std::invalid_argument(fmt::format(
            "the void fields would have {:.3g} voxels ({} x {} x {} of {:.4g} m) in their region, more than {:.0e}: "
            "give a larger `voxel` or a smaller `region`",
            pl.voxels(), pl.dims[0], pl.dims[1], pl.dims[2], pl.voxel, kMaxVoidVoxels));
    } catch (const std::invalid_argument& e) {
      throw ConfigError(spec.output.where("voids"), fmt::format("output.voids: {}", e.what()));
    }
  }
  return sim;
}

}  // namespace frmdem
