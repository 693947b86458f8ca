// One stage of the protocol: its settings, the loop of steps with its
// outputs, stop conditions, health and checkpoints, and its end.
#include <frmdem/measure/measure.hpp>

#include "run/driver.hpp"

#include <fmt/format.h>

#include <csignal>
#include <cmath>

namespace frmdem {

namespace {

std::string hms(double s) {
  if (!(s >= 0) || s > 1e7) return "--:--";
  const long t = static_cast<long>(s + 0.5);
  return t >= 3600 ? fmt::format("{}:{:02d}:{:02d}", t / 3600, (t / 60) % 60, t % 60)
                   : fmt::format("{}:{:02d}", t / 60, t % 60);
}

// A servo more than this far off its target in a stage that does not settle is warned of.
constexpr double kServoTolerance = 0.05;

}  // namespace

nlohmann::json progress_json(const StageProgress& p) {
  return {{"t0", p.t0},
          {"s0", p.s0},
          {"grow_left", p.grow_left},
          {"grow_target", p.grow_target},
          {"next_out", p.next_out},
          {"next_vtk", p.next_vtk},
          {"next_voids", p.next_voids},
          {"next_out_step", p.next_out_step},
          {"breakage0", totals_json(p.breakage0)},
          {"wall_before", p.wall_before}};
}

StageProgress progress_from(const nlohmann::json& j) {
  StageProgress p;
  p.t0 = j.at("t0").get<double>();
  p.s0 = j.at("s0").get<std::uint64_t>();
  p.grow_left = j.at("grow_left").get<std::uint64_t>();
  p.grow_target = j.at("grow_target").get<double>();
  p.next_out = j.at("next_out").get<double>();
  p.next_vtk = j.at("next_vtk").get<double>();
  p.next_voids = j.at("next_voids").get<double>();
  p.next_out_step = j.at("next_out_step").get<std::uint64_t>();
  p.breakage0 = totals_from(j.at("breakage0"));
  p.wall_before = j.at("wall_before").get<double>();
  return p;
}

void RunDriver::stage(std::size_t index) {
  StageRun s = begin_stage(index);
  // A resume enters the loop where the checkpoint was written.
  for (bool entering = s.resumed; step_once(s, entering); entering = false) {
  }
  end_stage(s);
}

StageRun RunDriver::begin_stage(std::size_t index) {
  const StageSpec& st = spec_.stages[index];
  StageRun s{index, st, loop_ && index == first_stage()};
  Simulation& sim = *sim_;
  for (const auto& [bi, ctl] : st.controls) sim.boundary(bi).control(ctl);
  sim.set_gravity(st.gravity.value_or(spec_.kernel.gravity));
  stage_name_ = st.name;
  stage_index_ = index;
  if (!s.resumed) sim.particles.pos0 = sim.particles.pos;  // VTK displacement counts from the start of the stage
  sim.set_friction(st.friction >= 0 ? st.friction : spec_.kernel.material.friction);
  sim.set_local_damping(st.local_damping >= 0 ? st.local_damping : spec_.kernel.material.local_damping);
  sim.set_wall_friction(st.wall_friction);
  sim.set_breakage_active(st.breaks());
  if (sim.breakage_active() && !breakage_started_) {
    breakage_started_ = true;
    out_->set_breakage_reference(sim);
  }
  if (st.grow_void_ratio == 0 && !out_->grading_reference_set()) {
    out_->set_grading_reference(sim);
    grading();  // frame 0: the reference grading
  }
  stage_rows_.clear();
  shear_ = false;
  if (s.resumed) resume_stage(s);
  else if (spec_.specimen.given) begin_specimen_stage(s);
  if (!s.resumed) start_stage(s);
  s.wall0 = Clock::now();
  s.out_every = st.output_every > 0 ? st.output_every : (st.max_time > 0 ? st.max_time / 100 : 0);
  s.out_steps = s.out_every > 0 ? 0 : std::max<std::uint64_t>(1, st.max_steps / 100);
  s.servo_worst.assign(sim.boundary_count(), 0.0);
  return s;
}

// The stage's state from the checkpoint; the boundaries' and criterion's
// saved states override the stage settings just applied.
void RunDriver::resume_stage(StageRun& s) {
  try {
    const auto& lp = *loop_;
    s.extra = lp.at("stage_extra");
    for (const auto& r : lp.at("stage_rows")) stage_rows_.push_back(row_from(r));
    shear_ = lp.at("shear").get<bool>();
    const auto& ref = lp.at("probe");
    probe_.set_reference_values(ref.at("height").get<double>(), ref.at("volume").get<double>(),
                                ref.at("d50").get<double>());
    if (s.extra.contains("platen_velocity")) drive_top(s.spec, s.extra["platen_velocity"].get<double>());
    s.progress = progress_from(lp.at("progress"));
  } catch (const nlohmann::json::exception& e) {
    corrupt_checkpoint(*ck_, "run.json", e);
  }
  load_plugin_states(*ck_, *sim_);
}

void RunDriver::start_stage(StageRun& s) {
  StageProgress& pr = s.progress;
  const Simulation& sim = *sim_;
  pr.t0 = sim.time();
  pr.s0 = sim.step_count();
  pr.next_out = pr.next_vtk = pr.next_voids = pr.t0;
  pr.next_out_step = pr.s0;
  pr.breakage0 = sim.breakage_totals();
  out_->log(fmt::format("stage {} '{}' begins at t = {:.6g} s{}", s.index + 1, s.spec.name, pr.t0,
                        sim.breakage_configured()
                            ? (sim.breakage_active() ? ", particles break (" + sim.breakage().criterion_name + ", " +
                                                           sim.breakage().layout_name + ")"
                                                     : ", no breakage")
                            : ""),
            !options_.quiet);
}

// One pass of the loop: the outputs and checks of the present state (unless
// the loop is entered from a checkpoint, whose state had them), then a step.
// False when the stage ends.
bool RunDriver::step_once(StageRun& s, bool entering) {
  if (!entering) {
    outputs_due(s);
    if (stop_condition(s)) return false;
    const std::uint64_t ns = sim_->step_count() - s.progress.s0;
    if (ns % spec_.output.health_every == 0) {
      if (auto bad = sim_->check_health()) {
        blowup(s, bad->what);
        return false;
      }
    }
    if (stopped_or_checkpointed(s)) return false;
  }
  grow_radii(s);
  try {
    sim_->step();
  } catch (const std::exception& e) {
    // A state the kernel cannot go on from (non-finite positions reach the
    // neighbour search before the next health check): a blow-up, diagnosed.
    auto bad = sim_->check_health();
    blowup(s, bad ? bad->what + " (" + e.what() + ")" : e.what());
    return false;
  }
  if (!sim_->breakage_events().empty()) {
    const auto t0 = Clock::now();
    out_->events(*sim_, stage_name_);
    times_.outputs += std::chrono::duration<double>(Clock::now() - t0).count();
  }
  particle_steps_ += static_cast<double>(sim_->particles.size());
  const auto now = Clock::now();
  if (!options_.quiet && std::chrono::duration<double>(now - s.last_progress).count() >= spec_.output.progress_every) {
    s.last_progress = now;
    progress_line(s, now);
  }
  return true;
}

void RunDriver::outputs_due(StageRun& s) {
  const StageSpec& st = s.spec;
  StageProgress& pr = s.progress;
  const Simulation& sim = *sim_;
  const std::uint64_t ns = sim.step_count() - pr.s0;
  if (s.out_every > 0 ? sim.time() >= pr.next_out - 1e-12 * s.out_every : ns >= pr.next_out_step - pr.s0) {
    row();
    watch_servos(s);
    if (s.out_every > 0) pr.next_out += s.out_every;
    else pr.next_out_step += s.out_steps;
  }
  if (st.vtk_every > 0 && sim.time() >= pr.next_vtk - 1e-12 * st.vtk_every) {
    if (spec_.output.vtk) frame();
    grading();  // grading curves with the frames, VTK or not
    pr.next_vtk += st.vtk_every;
  }
  const double voids_every = spec_.output.voids ? spec_.output.voids->every : 0;
  if (voids_every > 0 && sim.time() >= pr.next_voids - 1e-12 * voids_every) {
    void_field();
    pr.next_voids += voids_every;
  }
}

// The stage's own ends: limits, breakage events, axial strain, settled.
bool RunDriver::stop_condition(StageRun& s) const {
  const StageSpec& st = s.spec;
  const StageProgress& pr = s.progress;
  const Simulation& sim = *sim_;
  const double ts = sim.time() - pr.t0;
  const std::uint64_t ns = sim.step_count() - pr.s0;
  if (st.max_time > 0 && ts >= st.max_time * (1 - 1e-12)) s.reason = "time limit";
  else if (st.max_steps > 0 && ns >= st.max_steps) s.reason = "step limit";
  else if (st.stop_breakage_events > 0 && sim.breakage_totals().events - pr.breakage0.events >= st.stop_breakage_events)
    s.reason = "breakage events reached";
  else if (st.stop_axial_strain > 0 && probe_.measure_axial_strain(sim) >= st.stop_axial_strain)
    s.reason = "axial strain reached";
  else if (st.settles() && pr.grow_left == 0 && ts >= st.settle_after && ns % 100 == 0 && ns > 0) {
    const bool ke_ok = st.settle_ke == 0 || sim.kinetic_energy() / sim.particles.size() < st.settle_ke;
    const bool ub_ok = st.settle_unbalanced == 0 || sim.unbalanced_force_ratio() < st.settle_unbalanced;
    bool stress_ok = true;
    for (std::size_t b = 0; b < sim.boundary_count() && st.settle_stress > 0; ++b) {
      const BoundaryState bs = sim.boundary(b).state();
      if (bs.target_stress > 0 && std::abs(bs.stress - bs.target_stress) > st.settle_stress * bs.target_stress)
        stress_ok = false;
    }
    if (ke_ok && ub_ok && stress_ok) s.reason = "settled";
  }
  return !s.reason.empty();
}

// A stop asked for (a signal, or a test's step), and periodic checkpoints:
// both only where a resume rebuilds the same neighbour list
// (Simulation::checkpointable), so that the run goes on exactly as it would
// have. True when the run stops here.
bool RunDriver::stopped_or_checkpointed(StageRun& s) {
  if (const int sig = options_.stop.requested(); sig && !stop_signal_) stop_signal_ = sig;
  if (options_.stop_at_step > 0 && sim_->step_count() >= options_.stop_at_step && !stop_signal_) stop_signal_ = SIGTERM;
  const bool periodic =
      checkpoint_every_ > 0 && std::chrono::duration<double>(Clock::now() - last_checkpoint_).count() >= checkpoint_every_;
  if (!stop_signal_ && !periodic) return false;
  if (sim_->checkpointable()) {
    const std::string why = !stop_signal_ ? "periodic"
                            : stop_signal_ == SIGINT ? "interrupted (SIGINT)"
                                                     : "terminated (SIGTERM)";
    save_checkpoint(s, why, true);
    last_checkpoint_ = Clock::now();
    if (!stop_signal_) return false;
    s.reason = why;
    status_ = "interrupted";
    exit_code_ = 130;
    out_->log(fmt::format("checkpoint written to {}", (dir_ / "checkpoint").string()), true);
    return true;
  }
  // The kernel builds at least every max_build_interval steps; without that
  // bound, or past it, make a build (the run then differs in rounding from
  // one never stopped).
  const int wait = std::max(100, sim_->settings().max_build_interval + 1);
  if (stop_signal_ && ++stop_waited_ >= static_cast<std::uint64_t>(wait)) {
    sim_->request_rebuild();
  }
  return false;
}

void RunDriver::blowup(StageRun& s, const std::string& what) {
  s.reason = "numerical blow-up";
  status_ = "blowup";
  message_ = what;
  exit_code_ = 3;
}

// A servo that cannot hold its target in a stage that is not settling (its
// speed limit too low for the strain rate, say) changes the test silently:
// said once per stage in the log, and its worst at the end.
void RunDriver::watch_servos(StageRun& s) {
  if (s.spec.settles()) return;
  const Simulation& sim = *sim_;
  for (std::size_t b = 0; b < sim.boundary_count(); ++b) {
    const BoundaryState bs = sim.boundary(b).state();
    if (bs.mode != "servo" || !(bs.target_stress > 0)) continue;
    const double dev = bs.stress / bs.target_stress - 1;
    double& worst = s.servo_worst[b];
    if (std::abs(dev) <= std::abs(worst)) continue;
    if (std::abs(worst) <= kServoTolerance && std::abs(dev) > kServoTolerance)
      out_->log(fmt::format("warning: stage '{}': servo '{}' is {:+.1f} % off its target stress ({:.4g} Pa against "
                            "{:.4g} Pa) at t = {:.6g} s; if it stays off to one side, its max_velocity (or "
                            "integral_max_velocity) may be too low for the stage's strain rate; if it swings "
                            "from side to side, too high (the boundary rings)",
                            s.spec.name, sim.boundary_name(b), 100 * dev, bs.stress, bs.target_stress, sim.time()),
                true);
    worst = dev;
  }
}

void RunDriver::progress_line(const StageRun& s, Clock::time_point now) {
  const StageSpec& st = s.spec;
  const Simulation& sim = *sim_;
  const double el = std::chrono::duration<double>(now - s.wall0).count() + s.progress.wall_before;
  double frac = 0;
  if (st.max_time > 0) frac = (sim.time() - s.progress.t0) / st.max_time;
  if (st.max_steps > 0) frac = std::max(frac, double(sim.step_count() - s.progress.s0) / st.max_steps);
  if (st.stop_axial_strain > 0) frac = std::max(frac, probe_.measure_axial_strain(sim) / st.stop_axial_strain);
  const double eta = frac > 0 ? el * (1 - frac) / frac : -1;
  out_->log(fmt::format("{:>10}  step {:>9}  t {:.5f} s  particles {}  contacts {}  KE {:.3e} J  "
                        "unbalanced {:.3g}  {:.0f}%  ETA {}{}",
                        st.name, sim.step_count(), sim.time(), sim.particles.size(),
                        sim.pair_contacts() + sim.wall_contact_count(), sim.kinetic_energy(),
                        sim.unbalanced_force_ratio(), 100 * frac, hms(eta), st.settles() ? " (or when settled)" : ""),
            true);
}

void RunDriver::end_stage(StageRun& s) {
  const bool stopped = exit_code_ == 0 || exit_code_ == 130;  // not a blow-up: the state is worth a frame
  row();
  if (spec_.output.vtk && stopped) frame();
  if (stopped) grading();
  if (spec_.output.voids && stopped) void_field();
  const double wall = s.progress.wall_before + std::chrono::duration<double>(Clock::now() - s.wall0).count();
  out_->log(fmt::format("stage {} '{}' ends: {} at t = {:.6g} s after {} steps ({:.1f} s wall)", s.index + 1,
                        s.spec.name, s.reason, sim_->time(), sim_->step_count() - s.progress.s0, wall),
            !options_.quiet);
  if (exit_code_ == 3) out_->log("error: " + message_, true);
  for (std::size_t b = 0; b < s.servo_worst.size(); ++b)
    if (std::abs(s.servo_worst[b]) > kServoTolerance)
      out_->log(fmt::format("warning: stage '{}': servo '{}' was up to {:+.1f} % off its target stress{}", s.spec.name,
                            sim_->boundary_name(b), 100 * s.servo_worst[b], s.resumed ? " (since the resume)" : ""),
                true);
  stages_.push_back(stage_record(s, wall));
  if (spec_.specimen.given) {
    end_specimen_stage(s);
    stages_.back()["specimen"] = s.extra;
  }
  if (exit_code_ == 3) {
    // For diagnosis only: not where a resume could rebuild the same neighbour list, and it would blow up again.
    save_checkpoint(s, "blowup", false);
    out_->log(fmt::format("checkpoint written to {}", (dir_ / "checkpoint").string()), true);
  }
}

nlohmann::json RunDriver::stage_record(const StageRun& s, double wall) const {
  const Simulation& sim = *sim_;
  nlohmann::json j = {{"name", s.spec.name},
                      {"end_reason", s.reason},
                      {"start_time", s.progress.t0},
                      {"end_time", sim.time()},
                      {"steps", sim.step_count() - s.progress.s0},
                      {"wall_seconds", wall},
                      {"kinetic_energy", sim.kinetic_energy()},
                      {"unbalanced_force_ratio", sim.unbalanced_force_ratio()}};
  if (sim.breakage_configured()) {
    const BreakageTotals& bt = sim.breakage_totals();
    const BreakageTotals& b0 = s.progress.breakage0;
    j["breakage"] = {{"active", sim.breakage_active()},
                     {"events", bt.events - b0.events},
                     {"volume_lost", bt.volume_lost - b0.volume_lost},
                     {"mass_lost", bt.mass_lost - b0.mass_lost},
                     {"energy_injected", bt.energy_injected - b0.energy_injected},
                     {"removed_fragments", bt.removed - b0.removed},
                     {"removed_volume", bt.volume_removed - b0.volume_removed}};
  }
  return j;
}

// Everything the run needs to continue from here, with the kernel's,
// boundaries' and criterion's own state.
void RunDriver::save_checkpoint(const StageRun& s, const std::string& why, bool resumable) {
  const auto t_write = Clock::now();
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& r : stage_rows_) rows.push_back(row_json(r));
  StageProgress pr = s.progress;
  pr.wall_before += std::chrono::duration<double>(t_write - s.wall0).count();
  RunTimes t = times_;
  t.kernel = sim_->phase_times();
  const nlohmann::json loop = {
      {"stage", s.index},
      {"stages", stages_},
      {"breakage_started", breakage_started_},
      {"stage_extra", s.extra},
      {"stage_rows", rows},
      {"shear", shear_},
      {"probe", {{"height", probe_.reference_height()}, {"volume", probe_.reference_volume()}, {"d50", probe_.d50()}}},
      {"progress", progress_json(pr)},
      {"last_outputs", {{"row", last_row_}, {"frame", last_frame_}, {"gsd", last_gsd_}, {"voids", last_voids_}}},
      {"particle_steps", particle_steps_},
      {"wall_seconds", wall_before_ + std::chrono::duration<double>(t_write - wall0_).count()},
      {"timing", times_json(t)},
      {"neighbor_counts", neighbor_counts_json(sim_->neighbor_counts())},
  };
  write_checkpoint(dir_, *sim_, why, resumable, {{"loop", loop}, {"folder", out_->save()}}, config_text_);
  const double took = std::chrono::duration<double>(Clock::now() - t_write).count();
  times_.checkpoints += took;
  out_->log(fmt::format("checkpoint at step {}, t = {:.6g} s ({}): {} ({:.2f} s)", sim_->step_count(), sim_->time(),
                        why, (dir_ / "checkpoint").string(), took),
            false);
}

}  // namespace frmdem
