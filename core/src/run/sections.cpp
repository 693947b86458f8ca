// The run file's sections: every key with its unit, default, bounds and
// meaning. Defaults of what the kernel also takes without a run file (the
// material, the time step, the neighbour search) come from the kernel's own
// structs, so each is written once.
#include <frmdem/config/units.hpp>
#include <frmdem/run/spec.hpp>

#include "run/sections.hpp"

#include <fmt/format.h>

#include <optional>

namespace frmdem::sections {

using namespace config;

namespace {

std::string integer_text(long long v) { return std::to_string(v); }
std::string vector_text(const Vec3& v) {
  return fmt::format("[{}, {}, {}]", format_number(v.x()), format_number(v.y()), format_number(v.z()));
}

}  // namespace

const Specs& top() {
  static const Specs s = {
      string("name", "", "run name (default: the file name without extension)"),
      integer("seed", "1", "seed of every random stream (specimen generation)"),
      integer("threads", "0", "OpenMP threads (0: all cores); results are identical for any count"),
      node("plugin_path", false, "extra folders searched for plugin libraries, before FRMDEM_PLUGIN_PATH"),
      node("material", false, "particle material: density, moduli, friction, restitution, damping"),
      vector3("gravity", "m/s^2", vector_text(KernelSettings{}.gravity), "gravitational acceleration"),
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
  return s;
}

const Specs& material() {
  static const Material m{};
  static const Specs s = {
      bounded(quantity("density", "kg/m^3", default_of(m.density, "kg/m^3"), "solid density"), 1e-300),
      bounded(quantity("shear_modulus", "Pa", default_of(m.shear_modulus, "GPa"),
                       "shear modulus G of the Hertz-Mindlin law"),
              1e-300),
      bounded(quantity("poisson_ratio", "", default_of(m.poisson, ""), "Poisson's ratio"), -1, 0.5),
      bounded(quantity("friction", "", default_of(m.friction, ""), "particle-particle Coulomb friction coefficient"),
              0),
      bounded(quantity("restitution", "", default_of(m.restitution, ""), "normal coefficient of restitution (1: elastic)"),
              1e-6, 1),
      bounded(quantity("rolling_friction", "", default_of(m.rolling_friction, ""), "rolling resistance coefficient (0: off)"),
              0),
      bounded(quantity("local_damping", "", default_of(m.local_damping, ""),
                       "Cundall local non-viscous damping (0: off; quasi-static work)"),
              0, 0.99),
  };
  return s;
}

const Specs& time_step() {
  static const KernelSettings k{};
  static const Specs s = {
      bounded(quantity("safety", "", default_of(k.dt_safety, ""), "fraction of the Rayleigh step at the smallest radius"),
              1e-6, 1),
      bounded(quantity("fixed", "s", default_of(k.dt_fixed, ""), "a fixed step instead (0: Rayleigh x safety)"), 0),
  };
  return s;
}

const Specs& neighbor() {
  static const KernelSettings k{};
  static const Specs s = {
      bounded(quantity("skin", "m", default_of(k.skin, ""), "Verlet skin (0: 0.2 x the smallest radius)"), 0),
      bounded(integer("sort_every", integer_text(k.sort_every),
                      "re-sort particles for memory locality every this many rebuilds (0: never)"),
              0),
      bounded(quantity("refresh_share", "", default_of(k.refresh_share, ""),
                       "up to this share of the particles past their skin is re-referenced alone, without a "
                       "build (0: always build)"),
              0, 1),
      bounded(integer("max_build_interval", integer_text(k.max_build_interval),
                      "a full build at least every this many steps; checkpoints wait for one (0: only when "
                      "needed)"),
              0),
  };
  return s;
}

const Specs& domain() {
  static const Specs s = {
      vector3("lo", "m", std::nullopt, "lower corner"),
      vector3("hi", "m", std::nullopt, "upper corner"),
  };
  return s;
}

const Specs& particles() {
  static const Specs s = {
      string("from", "", "packing file to start from (packing.csv of an earlier run, or x y z r .xyzr)"),
      node("generate", false, "generate a specimen: count, grading, region"),
  };
  return s;
}

const Specs& generate() {
  static const GenerateSpec g{};
  static const Specs s = {
      bounded(integer("count", std::nullopt, "number of spheres"), 1),
      node("grading", true, "grading curve: `sizes` (sieve sizes) and `passing` (percent passing by mass)"),
      node("region", true, "where to place them: shape cylinder (center, radius, z_min, z_max) or box (lo, hi)"),
      bounded(integer("attempts", integer_text(g.attempts), "placement tries per sphere before giving up"), 1),
      bounded(quantity("scale", "", default_of(g.scale, ""),
                       "place at this fraction of the drawn diameters (then `grow` in a stage)"),
              0.05, 1),
  };
  return s;
}

const Specs& grading() {
  static const Specs s = {
      quantity_list("sizes", "m", std::nullopt, "sieve sizes, ascending"),
      quantity_list("passing", "", std::nullopt, "percent passing by mass at each size (\"30 %\" or 0.3)"),
  };
  return s;
}

const Specs& region() {
  static const Specs s = {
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

const Specs& boundary() {
  static const Specs s = {
      string("name", std::nullopt, "the boundary's name (stages, outputs and `specimen` refer to it)"),
      string("type", std::nullopt, "the boundary plugin (`frmdem plugins` lists them)"),
  };
  return s;
}

const Specs& specimen() {
  static const Specs s = {
      string("bottom", std::nullopt, "bottom platen (boundary name)"),
      string("top", std::nullopt, "top platen, the one that moves in shear"),
      string("lateral", std::nullopt, "lateral boundary: cylinder, servo_cylinder or membrane"),
  };
  return s;
}

const Specs& breakage() {
  static const Specs s = {
      node("criterion", true, "breakage criterion plugin: {type: max_contact_force, ...}"),
      node("layout", true, "fragment layout plugin: {type: dfm | expansion | overlap | mass_scaled, ...}"),
      quantity("min_age", "s", "0", "a daughter may break only this long after its creation (0: at once)"),
      integer("max_particles", "0",
              "stop the run (a breakage cascade) above this many particles; 0: 50 x the initial count"),
      choice("engulfed", {"remove", "keep"}, "remove",
             "a fragment pressed past its centre into a grain or a wall: removed as fines, or kept"),
  };
  return s;
}

const Specs& plugin_choice() {
  static const Specs s = {
      string("type", std::nullopt, "the plugin (`frmdem plugins` lists them); the plugin's parameters follow"),
  };
  return s;
}

const Specs& stage() {
  static const Specs s = {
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
      quantity("inertial_number", "", "0",
               "choose the axial strain rate from I = rate d50 sqrt(rho / sigma_3); 1e-3 when the stage stops on "
               "axial strain and no rate is given"),
  };
  return s;
}

const Specs& stage_gravity() {
  static const Specs s = {vector3("gravity", "m/s^2", std::nullopt, "stage gravity")};
  return s;
}

const Specs& stop() {
  static const Specs s = {
      bounded(quantity("time", "s", "0", "stage duration limit (simulated time)"), 0),
      bounded(integer("steps", "0", "stage step limit"), 0),
      quantity("axial_strain", "", "0", "end the stage at this axial strain of the specimen (\"30 %\")"),
      node("settled", false, "end early once settled: kinetic_energy (per particle), unbalanced_force, after"),
      bounded(integer("breakage_events", "0", "end the stage once this many particles have broken in it (0: no)"), 0),
  };
  return s;
}

const Specs& settled() {
  static const Specs s = {
      bounded(quantity("kinetic_energy", "J", "0", "mean kinetic energy per particle below this (0: not checked)"), 0),
      bounded(quantity("unbalanced_force", "", "0", "unbalanced force ratio below this (0: not checked)"), 0),
      bounded(quantity("after", "s", "0", "start checking after this much stage time"), 0),
      bounded(quantity("stress", "", "0", "every servo-controlled boundary within this relative error of its target"),
              0),
  };
  return s;
}

const Specs& grow() {
  static const Specs s = {
      bounded(quantity("void_ratio", "", std::nullopt, "target void ratio of the specimen"), 0.01),
      bounded(integer("steps", "20000", "steps over which the radii grow"), 1),
  };
  return s;
}

const Specs& stage_output() {
  static const Specs s = {
      bounded(quantity("every", "s", "0",
                       "simulated time between timeseries rows (0: 1/100 of the stage's time or step limit)"),
              0),
      bounded(quantity("vtk_every", "s", "0", "simulated time between VTK frames (0: stage end only)"), 0),
  };
  return s;
}

const Specs& output() {
  static const KernelSettings k{};
  static const Specs s = {
      boolean("vtk", "true", "write VTK particle and wall files with .pvd series"),
      boolean("force_chains", "false", "also write each VTK frame's contacts as lines with their forces"),
      node("section", false,
           "also write each VTK frame's displacement and velocity coarse-grained on the central x-z section: "
           "true or {spacing, width}"),
      bounded(quantity("progress_every", "s", "2 s", "wall-clock seconds between progress lines"), 0),
      bounded(integer("health_every", "100", "steps between checks for NaN, escaped particles and absurd overlaps"),
              1),
      bounded(quantity("max_overlap", "", default_of(k.max_overlap, ""),
                       "overlap, as a fraction of the smaller radius, that stops the run"),
              0.01, 1),
      node("voids", false, "void fields with OpenVDB (level set, porosity, pore distance): {every, voxel, cell, ...}"),
      bounded(quantity("checkpoint_every", "s", "0",
                       "wall-clock seconds between checkpoints a run can be resumed from (frmdem run --resume); 0: "
                       "only on Ctrl-C or SIGTERM"),
              0),
  };
  return s;
}

const Specs& section() {
  static const SectionSettings d{};
  static const Specs s = {
      bounded(quantity("spacing", "m", default_of(d.spacing, ""),
                       "distance between grid samples (0: the mean particle diameter)"),
              0),
      bounded(quantity("width", "m", default_of(d.width, ""),
                       "coarse-graining width: support radius of the linear-hat weight (0: twice the mean particle "
                       "diameter)"),
              0),
  };
  return s;
}

const Specs& voids() {
  static const voids::Options o{};
  static const Specs s = {
      bounded(quantity("every", "s", "0", "simulated time between void fields, from each stage start (0: stage ends only)"),
              0),
      bounded(quantity("voxel", "m", default_of(o.voxel, ""), "voxel edge (0: the smallest diameter at that output / 5)"),
              0),
      bounded(quantity("cell", "m", default_of(o.cell, ""),
                       "edge of the cells of the porosity field (0: twice the largest diameter)"),
              0),
      bounded(integer("bins", integer_text(o.bins), "bins of the pore-distance histogram"), 1, 100000),
      bounded(integer("min_pore_voxels", integer_text(static_cast<long long>(o.min_component_voxels)),
                      "void components of fewer voxels are specks, not pores"),
              1),
      node("region", false,
           "where voids count: shape box (lo, hi) or cylinder (center, radius, z_min, z_max); default the "
           "particles' bounding box shrunk by the largest radius"),
  };
  return s;
}

const Specs& voids_region(const std::string& shape) {
  static const Specs box = {
      choice("shape", {"box", "cylinder"}, std::nullopt, "region shape"),
      vector3("lo", "m", std::nullopt, "box lower corner"),
      vector3("hi", "m", std::nullopt, "box upper corner"),
  };
  static const Specs cylinder = {
      choice("shape", {"box", "cylinder"}, std::nullopt, "region shape"),
      vector3("center", "m", "[0, 0, 0]", "cylinder: a point of the vertical axis (x and y are used)"),
      quantity("radius", "m", std::nullopt, "cylinder radius"),
      quantity("z_min", "m", std::nullopt, "cylinder bottom"),
      quantity("z_max", "m", std::nullopt, "cylinder top"),
  };
  return shape == "box" ? box : cylinder;
}

}  // namespace frmdem::sections

namespace frmdem {

const std::vector<SchemaSection>& run_file_sections() {
  namespace s = sections;
  static const std::vector<SchemaSection> all = {
      {"(top level)", "the run file's sections and run-wide settings", s::top()},
      {"material", "the particles' material", s::material()},
      {"time_step", "the integrator's step", s::time_step()},
      {"neighbor", "the neighbour search", s::neighbor()},
      {"domain", "the box a particle may not leave", s::domain()},
      {"particles", "where the particles come from (exactly one key)", s::particles()},
      {"particles.generate", "a generated specimen", s::generate()},
      {"particles.generate.grading", "its grading curve", s::grading()},
      {"particles.generate.region", "where it is placed", s::region()},
      {"boundaries[]", "each boundary: these keys, then its plugin's parameters", s::boundary()},
      {"specimen", "the boundaries that enclose a triaxial specimen", s::specimen()},
      {"breakage", "particle breakage", s::breakage()},
      {"breakage.criterion, breakage.layout", "each: the plugin's name, then its parameters", s::plugin_choice()},
      {"protocol[]", "each stage of the protocol", s::stage()},
      {"protocol[].stop", "when a stage ends (a time or step limit is needed)", s::stop()},
      {"protocol[].stop.settled", "ending a stage early once settled (at least one of the first, second, fourth)",
       s::settled()},
      {"protocol[].grow", "growing the radii to a void ratio", s::grow()},
      {"protocol[].output", "a stage's output intervals", s::stage_output()},
      {"protocol[].boundaries.<name>", "a boundary's settings in a stage: its plugin's stage settings", {}},
      {"output", "what the run folder gets", s::output()},
      {"output.section", "the coarse-grained central section (or `section: true`)", s::section()},
      {"output.voids", "void fields (OpenVDB)", s::voids()},
      {"output.voids.region (box)", "a box region for the void fields", s::voids_region("box")},
      {"output.voids.region (cylinder)", "a cylinder region for the void fields", s::voids_region("cylinder")},
  };
  return all;
}

}  // namespace frmdem
