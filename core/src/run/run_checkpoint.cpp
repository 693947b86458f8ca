// A run's checkpoint folder, written whole and read back with every check
// before anything in the run folder changes.
#include <frmdem/io/checkpoint.hpp>
#include <frmdem/io/files.hpp>
#include <frmdem/io/packing.hpp>
#include <frmdem/plugin/state.hpp>
#include <frmdem/run/run.hpp>

#include "run/run_checkpoint.hpp"

#include <fmt/format.h>

#include <bit>
#include <fstream>
#include <iterator>
#include <sstream>
#include <variant>

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

namespace frmdem {

namespace fs = std::filesystem;

namespace {

// 2: plugin states in plugins.bin, named run.json records.
constexpr int kCheckpointFormat = 2;

// A whole checkpoint folder that a resume may continue from.
bool resumable_folder(const fs::path& ck) {
  try {
    const YAML::Node st = YAML::LoadFile((ck / "state.yaml").string());
    return st["resumable"] && st["resumable"].as<bool>();
  } catch (const std::exception&) {
    return false;
  }
}

// A plugin's saved state for reading by eye (state.yaml); the exact one is in plugins.bin.
YAML::Node state_yaml(const SavedState& s) {
  YAML::Node n(YAML::NodeType::Map);
  for (const auto& [key, value] : s.entries()) std::visit([&n, &key](const auto& v) { n[key] = v; }, value);
  return n;
}

// plugins.bin: each boundary's saved state by name, then the criterion's.
std::string plugin_states(const Simulation& sim) {
  ckpt::Writer w;
  w.put<std::uint64_t>(sim.boundary_count());
  for (std::size_t k = 0; k < sim.boundary_count(); ++k) {
    w.put(sim.boundary_name(k));
    ckpt::put_state(w, sim.boundary(k).save());
  }
  w.put<std::uint8_t>(sim.breakage_configured());
  if (sim.breakage_configured()) ckpt::put_state(w, sim.breakage().criterion->save());
  return w.bytes();
}

}  // namespace

std::string checkpoint_config(const RunSpec& spec) {
  YAML::Node r = YAML::Clone(spec.resolved);
  r.remove("threads");
  // How often checkpoints are written never changes the run (they are taken
  // at steps a fresh neighbour build reproduces), so it may change on resume.
  if (r["output"] && r["output"].IsMap()) r["output"].remove("checkpoint_every");
  r["frmdem_version"] = FRMDEM_VERSION;
  YAML::Emitter em;
  em << r;
  return std::string(em.c_str()) + "\n";
}

void write_checkpoint(const fs::path& dir, const Simulation& sim, const std::string& why, bool resumable,
                      const nlohmann::json& run, const std::string& config) {
  const fs::path final_dir = dir / "checkpoint";
  const fs::path tmp = dir / fmt::format("checkpoint.tmp-{}", ::getpid());
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  ckpt::Writer w;
  sim.save_state(w);
  io::write_file_atomic(tmp / "kernel.bin", w.bytes());
  io::write_file_atomic(tmp / "run.json", run.dump(1) + "\n");
  io::write_file_atomic(tmp / "config.yaml", config);
  // For reading by eye and for `particles: {from: .../checkpoint/packing.csv}`.
  io::write_packing(tmp / "packing.csv", sim.particles,
                    {{"time", fmt::format("{:.17g}", sim.time())},
                     {"step", std::to_string(sim.step_count())}, {"reason", why}});
  std::string hist = "id_i,id_j,shear_x,shear_y,shear_z\n";
  const auto& nb = sim.neighbors;
  for (std::size_t k = 0; k < nb.size(); ++k) {
    if (!nb.touching[k]) continue;
    hist += fmt::format("{},{},{:.17g},{:.17g},{:.17g}\n", sim.particles.id[nb.pi[k]], sim.particles.id[nb.pj[k]],
                        nb.shear[k].x(), nb.shear[k].y(), nb.shear[k].z());
  }
  io::write_file_atomic(tmp / "contacts.csv", hist);
  YAML::Node st;
  st["time"] = sim.time();
  st["step"] = sim.step_count();
  st["reason"] = why;
  st["resumable"] = resumable;
  st["format"] = kCheckpointFormat;
  io::write_file_atomic(tmp / "plugins.bin", plugin_states(sim));
  for (std::size_t k = 0; k < sim.boundary_count(); ++k)
    st["boundaries"][sim.boundary_name(k)] = state_yaml(sim.boundary(k).save());
  if (sim.breakage_configured()) st["criterion"] = state_yaml(sim.breakage().criterion->save());
  YAML::Emitter em;
  em << st;
  io::write_file_atomic(tmp / "state.yaml", std::string(em.c_str()) + "\n");  // last: its presence marks a whole folder
  // A blow-up's checkpoint is for diagnosis; the resumable one it replaces is
  // kept beside it as checkpoint.resumable/, so a run stopped by a guard that
  // can be raised (--max-particles) goes on from there instead of over. A new
  // resumable checkpoint makes that older one useless.
  const fs::path kept = dir / "checkpoint.resumable";
  const bool keep = !resumable && fs::exists(final_dir) && resumable_folder(final_dir);
  if (resumable || keep) fs::remove_all(kept);
  if (fs::exists(final_dir)) {
    // One atomic exchange where the file system has it; else two renames.
    if (::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, final_dir.c_str(), RENAME_EXCHANGE) != 0) {
      const fs::path old = dir / fmt::format("checkpoint.old-{}", ::getpid());
      fs::remove_all(old);
      fs::rename(final_dir, old);
      fs::rename(tmp, final_dir);
      if (keep) fs::rename(old, kept);
      else fs::remove_all(old);
    } else if (keep) {
      fs::rename(tmp, kept);  // the previous checkpoint, after the exchange
    }
    fs::remove_all(tmp);
  } else {
    fs::rename(tmp, final_dir);
  }
}

Checkpoint read_checkpoint(const fs::path& run_dir, const std::string& config) {
  Checkpoint c;
  c.dir = run_dir / "checkpoint";
  const fs::path sf = c.dir / "state.yaml";
  if (!fs::exists(sf))
    throw std::runtime_error(fmt::format("cannot resume: no checkpoint in {} (no {}); a checkpoint is written on "
                                         "Ctrl-C, SIGTERM and every output.checkpoint_every",
                                         run_dir.string(), sf.string()));
  try {
    c.state = YAML::LoadFile(sf.string());
  } catch (const YAML::Exception& e) {
    throw io::FileError(sf, e.mark.line + 1, "corrupt checkpoint file: " + e.msg);
  }
  if (!c.state["resumable"] || !c.state["resumable"].as<bool>()) {
    const fs::path kept = run_dir / "checkpoint.resumable";
    throw std::runtime_error(fmt::format(
        "cannot resume: {} was written at a {} (step {}); it is kept for diagnosis, and a resume would only repeat "
        "it{}",
        c.dir.string(), c.state["reason"].as<std::string>("?"), c.state["step"].as<std::string>("?"),
        resumable_folder(kept)
            ? fmt::format(". The last resumable checkpoint before it is {}: to go on from there (with a guard "
                          "raised, e.g. --max-particles), move it to {}",
                          kept.string(), c.dir.string())
            : ""));
  }
  const int format = c.state["format"] ? c.state["format"].as<int>(0) : 1;
  if (format != kCheckpointFormat)
    throw std::runtime_error(fmt::format("cannot resume: {} is of checkpoint format {}, this frmdem reads format {} "
                                         "(written by another version); start again without --resume",
                                         c.dir.string(), format, kCheckpointFormat));
  const fs::path cf = c.dir / "config.yaml";
  std::ifstream in(cf);
  if (!in) throw io::FileError(cf, 0, "cannot open the checkpoint file");
  const std::string saved((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (saved != config) {
    // The first line that differs says what changed.
    std::istringstream a(saved), b(config);
    std::string la, lb;
    int line = 0;
    for (;;) {
      ++line;
      const bool ga = static_cast<bool>(std::getline(a, la)), gb = static_cast<bool>(std::getline(b, lb));
      if (!ga || !gb || la != lb) {
        if (!ga) la = "(end)";
        if (!gb) lb = "(end)";
        break;
      }
    }
    throw std::runtime_error(fmt::format(
        "cannot resume: the run file's configuration differs from the one the checkpoint was made with ({}, line {}: "
        "checkpoint '{}', run file '{}'); restore the run file, or start again without --resume",
        cf.string(), line, la, lb));
  }
  const fs::path rf = c.dir / "run.json";
  std::ifstream rin(rf);
  if (!rin) throw io::FileError(rf, 0, "cannot open the checkpoint file");
  try {
    c.run = nlohmann::json::parse(rin);
  } catch (const nlohmann::json::exception& e) {
    throw io::FileError(rf, 0, std::string("corrupt checkpoint file: ") + e.what());
  }
  return c;
}

void load_plugin_states(const Checkpoint& ck, Simulation& sim) {
  try {
    ckpt::Reader r(ck.dir / "plugins.bin");
    const auto n = r.get<std::uint64_t>();
    if (n != sim.boundary_count()) r.fail(fmt::format("{} boundaries saved, the run has {}", n, sim.boundary_count()));
    for (std::size_t k = 0; k < n; ++k) {
      const std::string name = r.get_string();
      if (name != sim.boundary_name(k))
        r.fail(fmt::format("boundary '{}' saved where the run has '{}'", name, sim.boundary_name(k)));
      sim.boundary(k).load(ckpt::get_state(r));
    }
    if (r.get<std::uint8_t>() && sim.breakage_configured()) sim.breakage().criterion->load(ckpt::get_state(r));
  } catch (const io::FileError&) {
    throw;
  } catch (const std::runtime_error& e) {
    corrupt_checkpoint(ck, "plugins.bin", e);  // a saved state without what the plugin reads
  }
}

void corrupt_checkpoint(const Checkpoint& ck, const std::string& file, const std::exception& e) {
  throw io::FileError(ck.dir / file, 0, std::string("corrupt checkpoint file: ") + e.what());
}

// Cuts every appended file back to its size at the checkpoint.
void cut_back_outputs(const fs::path& run_dir, const nlohmann::json& files) {
  for (const auto& [name, size] : files.items()) {
    const fs::path f = run_dir / name;
    const auto want = size.get<std::uintmax_t>();
    std::error_code ec;
    const auto have = fs::file_size(f, ec);
    if (ec || have < want)
      throw io::FileError(f, 0, fmt::format("cannot resume: the checkpoint needs its first {} bytes, the file has {}",
                                            want, ec ? std::string("none (missing)") : std::to_string(have)));
    fs::resize_file(f, want);
  }
}


nlohmann::json times_json(const RunTimes& t) {
  const PhaseTimes& k = t.kernel;
  return {{"integrate", k.integrate}, {"boundaries", k.boundaries}, {"neighbors", k.neighbors},
          {"pairs", k.pairs},         {"walls", k.walls},           {"criteria", k.criteria},
          {"layouts", k.layouts},     {"engulfment", k.engulfment}, {"outputs", t.outputs},
          {"checkpoints", t.checkpoints}};
}

RunTimes times_from(const nlohmann::json& j) {
  RunTimes t;
  PhaseTimes& k = t.kernel;
  for (auto [key, into] : {std::pair{"integrate", &k.integrate}, {"boundaries", &k.boundaries},
                           {"neighbors", &k.neighbors}, {"pairs", &k.pairs}, {"walls", &k.walls},
                           {"criteria", &k.criteria}, {"layouts", &k.layouts}, {"engulfment", &k.engulfment},
                           {"outputs", &t.outputs}, {"checkpoints", &t.checkpoints}})
    *into = j.at(key).get<double>();
  return t;
}

namespace {
template <class C, class F>
void each_count(C& c, F&& f) {
  f("moved", c.moved);
  f("changed", c.changed);
  f("overflow", c.overflow);
  f("scheduled", c.scheduled);
  f("sorted", c.sorted);
  f("refreshes", c.refreshes);
  f("refreshed", c.refreshed);
}
}  // namespace

nlohmann::json neighbor_counts_json(const NeighborCounts& c) {
  nlohmann::json j = nlohmann::json::object();
  each_count(c, [&](const char* k, std::uint64_t v) { j[k] = v; });
  return j;
}

NeighborCounts neighbor_counts_from(const nlohmann::json& j) {
  NeighborCounts c;
  each_count(c, [&](const char* k, std::uint64_t& v) { v = j.at(k).get<std::uint64_t>(); });
  return c;
}

namespace {

// The fields of a specimen row, by name, for the checkpoint.
template <class Row, class F>
void each_field(Row& r, F&& f) {
  f("axial_strain", r.axial_strain);
  f("volumetric_strain", r.volumetric_strain);
  f("void_ratio", r.void_ratio);
  f("sigma_1", r.sigma_1);
  f("sigma_3", r.sigma_3);
  f("stress_ratio", r.stress_ratio);
  f("p_boundary", r.p_boundary);
  f("q_boundary", r.q_boundary);
  f("p", r.p);
  f("q", r.q);
  f("q_over_p", r.q_over_p);
  f("coordination", r.coordination);
  f("mechanical_coordination", r.mechanical_coordination);
  f("rattlers", r.rattlers);
  f("axial_rate", r.axial_rate);
  f("inertial_number", r.inertial_number);
}

}  // namespace

nlohmann::json row_json(const SpecimenRow& r) {
  nlohmann::json j = nlohmann::json::object();
  each_field(r, [&j](const char* name, double v) { j[name] = std::bit_cast<std::uint64_t>(v); });
  nlohmann::json lw = nlohmann::json::array();
  for (int k = 0; k < 9; ++k) lw.push_back(std::bit_cast<std::uint64_t>(r.love_weber.data()[k]));
  j["love_weber"] = lw;
  return j;
}

SpecimenRow row_from(const nlohmann::json& j) {
  SpecimenRow r;
  each_field(r, [&j](const char* name, double& v) { v = std::bit_cast<double>(j.at(name).get<std::uint64_t>()); });
  const auto& lw = j.at("love_weber");
  for (int k = 0; k < 9; ++k) r.love_weber.data()[k] = std::bit_cast<double>(lw.at(k).get<std::uint64_t>());
  return r;
}

nlohmann::json totals_json(const BreakageTotals& t) {
  return {{"events", t.events},
          {"local_steps", t.local_steps},
          {"volume_lost", t.volume_lost},
          {"mass_lost", t.mass_lost},
          {"energy_injected", t.energy_injected},
          {"removed", t.removed},
          {"volume_removed", t.volume_removed},
          {"mass_removed", t.mass_removed},
          {"deferred_checks", t.deferred_checks}};
}

BreakageTotals totals_from(const nlohmann::json& j) {
  BreakageTotals t;
  t.events = j.at("events").get<std::uint64_t>();
  t.local_steps = j.at("local_steps").get<std::uint64_t>();
  t.volume_lost = j.at("volume_lost").get<double>();
  t.mass_lost = j.at("mass_lost").get<double>();
  t.energy_injected = j.at("energy_injected").get<double>();
  t.removed = j.at("removed").get<std::uint64_t>();
  t.volume_removed = j.at("volume_removed").get<double>();
  t.mass_removed = j.at("mass_removed").get<double>();
  t.deferred_checks = j.at("deferred_checks").get<std::uint64_t>();
  return t;
}

bool resumable_checkpoint(const fs::path& run_folder, const RunSpec& spec) {
  try {
    read_checkpoint(run_folder, checkpoint_config(spec));
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace frmdem
