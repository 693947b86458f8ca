// Campaigns (campaign.hpp): the campaign file, each run's file derived from
// the base run file, and the run folders prepared before anything runs.
#include <frmdem/config/yaml.hpp>
#include <frmdem/io/files.hpp>
#include <frmdem/run/campaign.hpp>
#include <frmdem/run/run.hpp>

#include "run/campaign_internal.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>

namespace fs = std::filesystem;

namespace frmdem {

namespace {

[[noreturn]] void fail_at(const YAML::Node& n, const std::string& file, const std::string& msg) {
  throw config::ConfigError(config::location_of(n, file), msg);
}

std::string label_of(std::string text) {
  std::string out;
  for (const char c : text) {
    if (c == ' ') continue;
    out += (c == '/' || c == '\\') ? '_' : c;
  }
  return out;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A run file's text without its comment lines (the campaign's header).
std::string without_comment_lines(const std::string& text) {
  std::string out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);)
    if (line.rfind('#', 0) != 0) out += line + '\n';
  return out;
}

}  // namespace

namespace campaign {

bool applies(const CampaignRun& run, const std::string& key) {
  return !(run.layout == "none" && key.rfind("breakage.", 0) == 0);
}

std::optional<nlohmann::json> read_summary(const fs::path& folder) {
  const fs::path f = folder / "summary.json";
  if (!fs::exists(f)) return std::nullopt;
  try {
    return nlohmann::json::parse(std::ifstream(f));
  } catch (const std::exception&) {
    return std::nullopt;  // half-written by a run that was killed: run it again
  }
}

fs::path run_folder(const fs::path& dir, const CampaignRun& r) { return dir / "runs" / r.label; }

}  // namespace campaign

using campaign::applies;

bool campaign_run_completed(const fs::path& folder) {
  const auto s = campaign::read_summary(folder);
  return s && s->value("status", "") == "completed";
}

CampaignSpec load_campaign(const fs::path& file, PluginRegistry& registry) {
  using namespace config;
  const std::string fname = file.string();
  const YAML::Node root = load_file(fname);
  require_map_root(root, fname, "a campaign file must be a YAML map with keys: run, pressures, layouts");
  static const std::vector<ParamSpec> keys = {
      string("name", "campaign", "campaign name (default: the file name without extension)"),
      string("run", std::nullopt, "the run file the runs are made from, relative to this file"),
      quantity_list("pressures", "Pa", std::nullopt, "confining pressures: every protocol `stress` is set to each"),
      node("layouts", true, "fragment layouts: `none` (no breakage) or layout plugin names"),
      integer("threads", "1", "threads per run"),
      quantity("p_a", "Pa", "101.325 kPa", "atmospheric pressure of Eq. 11"),
      quantity("xi", "", "0.7", "exponent xi of Eq. 11"),
      node("per_pressure", false,
           "settings that change with the pressure: dotted path in the run file -> one value per pressure"),
  };
  const Params c = validate(root, keys, fname, "campaign");
  CampaignSpec s;
  s.file = fs::absolute(file);
  s.name = c.given("name") ? c.string("name") : file.stem().string();
  s.threads = static_cast<int>(c.integer("threads"));
  if (s.threads < 1) c.fail("threads", "threads per run must be at least 1");
  s.p_a = c.quantity("p_a");
  s.xi = c.quantity("xi");
  if (!(s.p_a > 0)) c.fail("p_a", "p_a must be positive");
  if (!(s.xi > 0)) c.fail("xi", "xi must be positive");

  s.base = s.file.parent_path() / c.string("run");
  if (!fs::is_regular_file(s.base)) c.fail("run", "no run file " + s.base.string());
  s.base_node = load_file(s.base.string());
  if (!s.base_node.IsMap() || !s.base_node["protocol"])
    c.fail("run", s.base.string() + " is not a run file with a protocol");
  const bool has_breakage = static_cast<bool>(s.base_node["breakage"]);

  const YAML::Node lay = config::yaml_of(c, "layouts");
  if (!lay.IsSequence() || lay.size() == 0)
    fail_at(lay, fname, "layouts must be a list, e.g. [none, dfm, expansion]");
  for (const auto& l : lay) {
    if (!l.IsScalar()) fail_at(l, fname, "a layout is a name: none, dfm, expansion, ...");
    const std::string name = l.as<std::string>();
    if (name != "none") {
      try {
        registry.find(PluginKind::Layout, name);
      } catch (const std::exception& e) {
        fail_at(l, fname, e.what());
      }
      if (!has_breakage)
        fail_at(l, fname, fmt::format("layout '{}' needs a breakage section in {}", name, s.base.string()));
    }
    if (std::find(s.layouts.begin(), s.layouts.end(), name) != s.layouts.end())
      fail_at(l, fname, "layout '" + name + "' is listed twice");
    s.layouts.push_back(name);
  }
  const YAML::Node pn = config::yaml_of(c, "pressures");
  const std::vector<double> pv = c.quantities("pressures");
  if (pv.empty()) c.fail("pressures", "pressures must list at least one confining pressure");
  // per_pressure: each key names a scalar the run file already has (so a typo
  // cannot add a setting nobody reads); each value list has one per pressure.
  std::vector<std::vector<std::string>> per_values;
  if (c.given("per_pressure")) {
    const YAML::Node pp = config::yaml_of(c, "per_pressure");
    if (!pp.IsMap())
      fail_at(pp, fname, "per_pressure must be a map, e.g. {breakage.criterion.theta_0: [3 deg, 4 deg]}");
    for (auto it = pp.begin(); it != pp.end(); ++it) {
      const std::string key = scalar_text(it->first, fname, "a per_pressure key");
      YAML::Node at = s.base_node;
      std::string walked;
      for (std::size_t b = 0; b <= key.size();) {
        const std::size_t e = std::min(key.find('.', b), key.size());
        const std::string part = key.substr(b, e - b);
        walked += (walked.empty() ? "" : ".") + part;
        const YAML::Node& here = at;  // const: looking must not add the key
        if (part.empty() || !here.IsMap() || !here[part])
          fail_at(it->first, fname, fmt::format("per_pressure: {} has no '{}' (a dotted path to a setting it has)",
                                                s.base.string(), walked));
        at.reset(here[part]);
        b = e + 1;
      }
      if (!at.IsScalar())
        fail_at(it->first, fname, fmt::format("per_pressure: '{}' in {} is not a single value", key, s.base.string()));
      const YAML::Node v = it->second;
      if (!v.IsSequence() || v.size() != pv.size())
        fail_at(v, fname, fmt::format("per_pressure '{}' needs a list of {} values, one per pressure", key, pv.size()));
      std::vector<std::string> vals;
      for (const auto& x : v) {
        if (!x.IsScalar()) fail_at(x, fname, "a per_pressure value is a single value, e.g. 4 deg");
        vals.push_back(x.as<std::string>());
      }
      s.per_pressure_keys.push_back(key);
      per_values.push_back(std::move(vals));
    }
  }
  for (std::size_t k = 0; k < pv.size(); ++k) {
    if (!(pv[k] > 0)) fail_at(pn[k], fname, "a confining pressure must be positive");
    for (const auto& l : s.layouts) {
      CampaignRun r;
      r.layout = l;
      r.pressure_text = pn[k].as<std::string>();
      r.pressure = pv[k];
      r.label = l + "_" + label_of(r.pressure_text);
      for (std::size_t q = 0; q < s.per_pressure_keys.size(); ++q)
        r.settings.emplace_back(s.per_pressure_keys[q], per_values[q][k]);
      for (const auto& o : s.runs)
        if (o.label == r.label) fail_at(pn[k], fname, "pressure '" + r.pressure_text + "' is listed twice");
      s.runs.push_back(r);
    }
  }
  return s;
}

YAML::Node campaign_run_file(const CampaignSpec& spec, const CampaignRun& run) {
  YAML::Node n = YAML::Clone(spec.base_node);
  n["name"] = run.label;
  for (YAML::Node stage : n["protocol"]) {
    if (!stage.IsMap() || !stage["boundaries"] || !stage["boundaries"].IsMap()) continue;
    for (auto it = stage["boundaries"].begin(); it != stage["boundaries"].end(); ++it) {
      YAML::Node b = it->second;
      if (b.IsMap() && b["stress"]) b["stress"] = run.pressure_text;
    }
  }
  for (const auto& [key, value] : run.settings) {
    if (!applies(run, key)) continue;
    YAML::Node at = n;
    for (std::size_t b = 0; b <= key.size();) {
      const std::size_t e = std::min(key.find('.', b), key.size());
      at.reset(at[key.substr(b, e - b)]);
      b = e + 1;
    }
    at = value;
  }
  if (run.layout == "none") {
    n.remove("breakage");
  } else {
    YAML::Node l;
    l["type"] = run.layout;
    n["breakage"]["layout"] = l;
  }
  if (n["particles"] && n["particles"].IsMap() && n["particles"]["from"] && n["particles"]["from"].IsScalar()) {
    const fs::path from = n["particles"]["from"].as<std::string>();
    if (from.is_relative()) n["particles"]["from"] = (spec.base.parent_path() / from).lexically_normal().string();
  }
  return n;
}


namespace {

// The text of one run's file: a header naming where it came from, then the file.
std::string run_file_text(const CampaignSpec& spec, const CampaignRun& r) {
  YAML::Emitter em;
  em << campaign_run_file(spec, r);
  std::string varied;
  for (const auto& [k, v] : r.settings)
    if (applies(r, k)) varied += fmt::format(", {} = {}", k, v);
  return fmt::format("# made by `frmdem campaign {}` from {} ({} at sigma_3 = {}{})\n{}\n", spec.file.string(),
                     spec.base.string(), r.layout, r.pressure_text, varied, em.c_str());
}

CampaignJob prepare_run(const CampaignSpec& spec, const CampaignRun& r, PluginRegistry& registry, const fs::path& dir,
                        bool dry_run) {
  CampaignJob j;
  j.run = &r;
  j.folder = campaign::run_folder(dir, r);
  j.file = j.folder / "run.yaml";
  fs::create_directories(j.folder);
  const std::string text = run_file_text(spec, r);
  // The run's configuration decides, not the header line: it names the
  // campaign file by its path, and a completed run must stay completed
  // however the same campaign is named.
  const std::string old = fs::exists(j.file) ? read_text(j.file) : std::string();
  const bool same = !old.empty() && without_comment_lines(old) == without_comment_lines(text);
  {
    const io::FolderLock held(j.folder, "run folder");  // a run still going there: stop before writing
  }
  const bool holds_results = fs::exists(j.folder / "summary.json") || fs::exists(j.folder / "checkpoint") ||
                             fs::exists(j.folder / "checkpoint.resumable");
  // A changed file is validated beside the old one and put in place only
  // when every run's file has validated, so a bad one leaves the others as
  // they were. A dry run never puts a changed file over a folder's results:
  // the next campaign would take them for this file's.
  fs::path written = j.file;
  if (old != text) {
    if (dry_run) written = same || !holds_results ? j.file : j.folder / "run.yaml.dry-run";
    else written = j.folder / "run.yaml.new";
    if (!(dry_run && same)) io::write_file_atomic(written, text);
  }
  const RunSpec rs = load_run_spec(written, registry);
  j.skip = same && campaign_run_completed(j.folder);
  j.resume = same && !j.skip && resumable_checkpoint(j.folder, rs);
  j.new_file = written;
  j.changed = !same;
  return j;
}

}  // namespace

std::vector<CampaignJob> prepare_campaign_runs(const CampaignSpec& spec, PluginRegistry& registry, const fs::path& dir,
                                               bool dry_run) {
  std::vector<CampaignJob> jobs;
  for (const CampaignRun& r : spec.runs) jobs.push_back(prepare_run(spec, r, registry, dir, dry_run));
  return jobs;
}

void commit_campaign_files(const std::vector<CampaignJob>& jobs) {
  for (const CampaignJob& j : jobs) {
    if (j.new_file != j.file) {
      // Results made from another file are not this run's: kept aside, and
      // the run starts over (campaign_run_completed no longer finds them).
      if (j.changed && fs::exists(j.folder / "summary.json"))
        fs::rename(j.folder / "summary.json", j.folder / "summary.superseded.json");
      fs::rename(j.new_file, j.file);
    }
    fs::remove(j.folder / "run.yaml.dry-run");
  }
}

}  // namespace frmdem
