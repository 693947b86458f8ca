// Parsing and validating a run file against the kernel's and the plugins'
// declarations: each section once, into its typed struct.
#include <frmdem/config/yaml.hpp>
#include <frmdem/run/run.hpp>

#include "run/load.hpp"
#include "run/sections.hpp"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>

namespace frmdem {

using namespace config;
namespace fs = std::filesystem;

namespace load {

Params sub(const Context& c, const Params& parent, const std::string& key, const std::vector<ParamSpec>& specs,
           const std::string& context) {
  if (parent.given(key)) return validate(yaml_of(parent, key), specs, c.file, context);
  return validate(YAML::Node(YAML::NodeType::Map), specs, c.file, context);
}

void fail_at(const Context& c, const YAML::Node& n, const std::string& message) {
  throw ConfigError(location_of(n, c.file), message);
}

}  // namespace load

namespace {

using load::Context;
using load::fail_at;
using load::sub;

Vec3 vec3(const std::vector<double>& v) { return Vec3(v[0], v[1], v[2]); }

void plugin_path(const Context& c, const Params& top, const fs::path& file) {
  if (!top.given("plugin_path")) return;
  const YAML::Node pp = yaml_of(top, "plugin_path");
  std::vector<YAML::Node> entries;
  if (pp.IsScalar()) entries.push_back(pp);
  else if (pp.IsSequence()) for (const auto& n : pp) entries.push_back(n);
  else fail_at(c, pp, "plugin_path must be a folder or a list of folders");
  for (const auto& n : entries) {
    if (!n.IsScalar()) fail_at(c, n, "plugin_path entries must be folder names");
    fs::path d = n.as<std::string>();
    if (d.is_relative()) d = file.parent_path() / d;
    if (!fs::is_directory(d)) fail_at(c, n, "plugin folder '" + d.string() + "' does not exist");
  }
}

// seed, threads, material, gravity, time_step, neighbor, domain.
void kernel(const Context& c, const Params& top) {
  RunSpec& spec = c.spec;
  spec.seed = static_cast<std::uint64_t>(top.integer("seed"));
  const long long threads = top.integer("threads");
  if (threads < 0) top.fail("threads", "threads must be 0 (all cores) or positive");
  spec.threads = threads == 0 ? omp_get_num_procs() : static_cast<int>(threads);

  const Params mat = sub(c, top, "material", sections::material(), "material");
  Material& m = spec.kernel.material;
  m.density = mat.quantity("density");
  m.shear_modulus = mat.quantity("shear_modulus");
  m.poisson = mat.quantity("poisson_ratio");
  m.friction = mat.quantity("friction");
  m.restitution = mat.quantity("restitution");
  m.rolling_friction = mat.quantity("rolling_friction");
  m.local_damping = mat.quantity("local_damping");
  const auto g = top.quantities("gravity");
  spec.kernel.gravity = vec3(g);
  const Params ts = sub(c, top, "time_step", sections::time_step(), "time_step");
  spec.kernel.dt_safety = ts.quantity("safety");
  spec.kernel.dt_fixed = ts.quantity("fixed");
  const Params nb = sub(c, top, "neighbor", sections::neighbor(), "neighbor");
  spec.kernel.skin = nb.quantity("skin");
  spec.kernel.sort_every = static_cast<int>(nb.integer("sort_every"));
  spec.kernel.refresh_share = nb.quantity("refresh_share");
  spec.kernel.max_build_interval = static_cast<int>(nb.integer("max_build_interval"));
  spec.kernel.threads = spec.threads;
  YAML::Node& res = c.resolved;
  res["name"] = spec.name;
  res["seed"] = spec.seed;
  res["threads"] = spec.threads;
  res["material"] = resolved(mat);
  res["gravity"] = std::vector<double>(g.begin(), g.end());
  res["time_step"] = resolved(ts);
  res["neighbor"] = resolved(nb);
  spec.domain_given = top.given("domain");
  if (spec.domain_given) {
    const Params dom = validate(yaml_of(top, "domain"), sections::domain(), c.file, "domain");
    spec.kernel.domain_lo = vec3(dom.quantities("lo"));
    spec.kernel.domain_hi = vec3(dom.quantities("hi"));
    if ((spec.kernel.domain_hi.array() <= spec.kernel.domain_lo.array()).any())
      dom.fail("hi", "the domain's upper corner must be above its lower corner in x, y and z");
    res["domain"] = resolved(dom);
  }
}

GenerateSpec generated(const Context& c, const Params& gp, YAML::Node& out) {
  const Params gr = validate(yaml_of(gp, "grading"), sections::grading(), c.file, "particles.generate.grading");
  GenerateSpec gs{};
  gs.grading = Grading{gr.quantities("sizes"), gr.quantities("passing")};
  try {
    gs.grading.check();
  } catch (const std::invalid_argument& e) {
    gr.fail("passing", e.what());
  }
  const Params rg = validate(yaml_of(gp, "region"), sections::region(), c.file, "particles.generate.region");
  const bool box = rg.string("shape") == "box";
  if (!box && (rg.quantity("radius") <= 0 || rg.quantity("z_max") <= rg.quantity("z_min")))
    throw ConfigError(rg.map_location(), "a cylinder region needs radius > 0 and z_max > z_min");
  gs.region.shape = box ? Region::Shape::Box : Region::Shape::Cylinder;
  gs.region.center = vec3(rg.quantities("center"));
  gs.region.radius = rg.quantity("radius");
  gs.region.z_min = rg.quantity("z_min");
  gs.region.z_max = rg.quantity("z_max");
  gs.region.lo = vec3(rg.quantities("lo"));
  gs.region.hi = vec3(rg.quantities("hi"));
  if (box && !(gs.region.hi.array() > gs.region.lo.array()).all())
    throw ConfigError(rg.map_location(), "a box region needs hi above lo in x, y and z");
  gs.count = static_cast<std::size_t>(gp.integer("count"));
  gs.attempts = static_cast<int>(gp.integer("attempts"));
  gs.scale = gp.quantity("scale");
  gs.density = c.spec.kernel.material.density;
  gs.seed = c.spec.seed;
  out = resolved(gp);
  out["grading"] = resolved(gr);
  out["region"] = resolved(rg);
  return gs;
}

// Exactly one source: a file or a generated specimen.
void particles(const Context& c, const Params& top, const fs::path& file) {
  const Params pp = sub(c, top, "particles", sections::particles(), "particles");
  const bool from = pp.given("from"), gen = pp.given("generate");
  if (from == gen)
    throw ConfigError(top.where("particles"), "particles needs exactly one of `from: <packing file>` or `generate: {...}`");
  ParticleSource& ps = c.spec.particles;
  ps.section = pp.map_location();
  YAML::Node rp = resolved(pp);
  if (from) {
    const fs::path pf = pp.string("from");
    fs::path found = pf;
    if (pf.is_relative() && !fs::exists(pf) && fs::exists(file.parent_path() / pf)) found = file.parent_path() / pf;
    if (!fs::exists(found))
      pp.fail("from", "packing file '" + pf.string() + "' not found (looked in the current folder and next to the run file)");
    ps.from = fs::absolute(found).lexically_normal();
    ps.where = pp.where("from");
    rp["from"] = ps.from.string();
  } else {
    const Params gp = validate(yaml_of(pp, "generate"), sections::generate(), c.file, "particles.generate");
    YAML::Node rg;
    ps.generate = generated(c, gp, rg);
    ps.where = pp.where("generate");
    rp["generate"] = rg;
  }
  c.resolved["particles"] = rp;
}

// A list of {name, type, plugin params}.
void boundaries(const Context& c, const Params& top) {
  YAML::Node res_b(YAML::NodeType::Sequence);
  if (top.given("boundaries")) {
    const YAML::Node bl = yaml_of(top, "boundaries");
    if (!bl.IsSequence()) fail_at(c, bl, "boundaries must be a list of maps, each with `name` and `type`");
    for (std::size_t k = 0; k < bl.size(); ++k) {
      const YAML::Node b = bl[k];
      const std::string ctx = fmt::format("boundaries[{}]", k);
      if (!b.IsMap()) fail_at(c, b, ctx + " must be a map with `name`, `type` and the plugin's parameters");
      if (!b["type"]) fail_at(c, b, "missing required key 'type' in " + ctx + " (the boundary plugin's name)");
      if (!b["name"]) fail_at(c, b, "missing required key 'name' in " + ctx + " (used by stages and outputs)");
      BoundarySpec bs;
      bs.type = scalar_text(b["type"], c.file, ctx + ".type");
      bs.name = scalar_text(b["name"], c.file, ctx + ".name");
      const LoadedPlugin* lp = nullptr;
      try {
        lp = &c.registry.find(PluginKind::Boundary, bs.type);
      } catch (const PluginError& e) {
        fail_at(c, b["type"], e.what());
      }
      if (c.spec.boundary_index(bs.name)) fail_at(c, b["name"], "duplicate boundary name '" + bs.name + "'");
      bs.params = validate(b, lp->info.params, c.file, fmt::format("{} ({})", ctx, bs.type), {"name", "type"});
      YAML::Node rb = resolved(bs.params);
      rb["name"] = bs.name;
      rb["type"] = bs.type;
      res_b.push_back(rb);
      c.spec.boundaries.push_back(std::move(bs));
    }
  }
  c.resolved["boundaries"] = res_b;
}

// {criterion: {type, ...}, layout: {type, ...}, ...}.
void breakage(const Context& c, const Params& top) {
  if (!top.given("breakage")) return;
  const Params bk = validate(yaml_of(top, "breakage"), sections::breakage(), c.file, "breakage");
  YAML::Node rbk;
  auto plugin = [&](const char* key, PluginKind kind, std::string& type, Params& params) {
    const YAML::Node n = yaml_of(bk, key);
    const std::string ctx = std::string("breakage.") + key;
    if (!n.IsMap()) fail_at(c, n, ctx + " must be a map with the plugin's `type` and its parameters");
    if (!n["type"]) fail_at(c, n, "missing required key 'type' in " + ctx + " (the plugin's name)");
    type = scalar_text(n["type"], c.file, ctx + ".type");
    const LoadedPlugin* lp = nullptr;
    try {
      lp = &c.registry.find(kind, type);
    } catch (const PluginError& e) {
      fail_at(c, n["type"], e.what());
    }
    params = validate(n, lp->info.params, c.file, fmt::format("{} ({})", ctx, type), {"type"});
    YAML::Node r = resolved(params);
    r["type"] = type;
    rbk[key] = r;
  };
  BreakageSpec b{};
  plugin("criterion", PluginKind::Criterion, b.criterion, b.criterion_params);
  plugin("layout", PluginKind::Layout, b.layout, b.layout_params);
  b.min_age = bk.quantity("min_age");
  if (b.min_age < 0) bk.fail("min_age", "min_age must be >= 0");
  if (bk.integer("max_particles") < 0) bk.fail("max_particles", "max_particles must be >= 0");
  b.max_particles = static_cast<std::size_t>(bk.integer("max_particles"));
  b.remove_engulfed = bk.string("engulfed") == "remove";
  rbk["min_age"] = b.min_age;
  rbk["max_particles"] = b.max_particles;
  rbk["engulfed"] = bk.string("engulfed");
  c.resolved["breakage"] = rbk;
  c.spec.breakage = std::move(b);
}

void specimen(const Context& c, const Params& top) {
  c.spec.specimen.given = top.given("specimen");
  if (!c.spec.specimen.given) return;
  const Params sm = validate(yaml_of(top, "specimen"), sections::specimen(), c.file, "specimen");
  auto index_of = [&](const char* key) {
    const std::string n = sm.string(key);
    const auto k = c.spec.boundary_index(n);
    if (!k) sm.fail(key, "no boundary named '" + n + "'");
    return *k;
  };
  c.spec.specimen.bottom = index_of("bottom");
  c.spec.specimen.top = index_of("top");
  c.spec.specimen.lateral = index_of("lateral");
  c.resolved["specimen"] = resolved(sm);
}

}  // namespace

std::optional<std::size_t> RunSpec::boundary_index(const std::string& n) const {
  for (std::size_t k = 0; k < boundaries.size(); ++k)
    if (boundaries[k].name == n) return k;
  return std::nullopt;
}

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
  RunSpec spec{};
  spec.file = file;
  YAML::Node res;
  const Context c{fname, registry, spec, res};
  const Params top = validate(root, sections::top(), fname, "the run file");
  spec.name = top.given("name") ? top.string("name") : file.stem().string();
  plugin_path(c, top, file);
  kernel(c, top);
  particles(c, top, file);
  boundaries(c, top);
  breakage(c, top);
  specimen(c, top);
  load::protocol(c, top);
  load::output(c, top);
  spec.resolved = res;
  return spec;
}

}  // namespace frmdem
