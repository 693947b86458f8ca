// VTK files of a run (written with VTK's XML writers): particles, walls,
// force chains and the coarse-grained section, and a ParaView .pvd series.
#pragma once
#include <frmdem/kernel/particles.hpp>

#include <filesystem>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace frmdem {
struct SurfaceMesh;   // frmdem/plugin/boundary.hpp
struct ForceChains;   // frmdem/measure/fields.hpp
struct SectionField;  // frmdem/measure/fields.hpp
}

namespace frmdem::io {

// ---- VTK ---------------------------------------------------------------

// What write_particles_vtp puts into the point data besides "radius",
// "velocity" (3 components) and "id" (64-bit integers).
struct ParticleVtkOptions {
  bool angular_velocity = false;  // "angular_velocity" (3)
  bool displacement = true;       // "displacement" (3): pos - pos0
  bool generation = true;         // "generation": 0 for original grains, +1 per breakage
  bool parent = false;            // "parent": parent id, -1 for none
  bool force = false;             // "force" (3): the last total force (contacts, gravity, damping)
  bool material = false;          // "material"
  bool strength = false;          // "strength"
  // Eq. 6 particle stress (compression positive), when a criterion had it
  // computed: "stress" (9, a tensor for ParaView), "stress_p" (tr/3) and
  // "stress_q" (sqrt(3 J2)). Needs one tensor per particle.
  const std::vector<Mat3>* stress = nullptr;
  // Caller's per-particle scalars, one value per particle (index order), e.g. "stress_q".
  std::vector<std::pair<std::string, std::span<const double>>> scalars;
  // Appended raw binary compressed with zlib (small, what ParaView expects);
  // false writes ASCII, for reading a file by eye.
  bool binary = true;
};

// Particles as a .vtp polydata: points at the centres, one vertex cell each.
// Ids (and parent ids) are written as signed 64-bit integers; kNoId becomes -1.
// Written atomically.
void write_particles_vtp(const std::filesystem::path& path, const Particles& p,
                         const ParticleVtkOptions& opt = {});

// A wall surface as a .vtp polydata of triangles. Written atomically.
void write_mesh_vtp(const std::filesystem::path& path, const SurfaceMesh& mesh, bool binary = true);

// Force chains as a .vtp polydata: one line cell per contact, with cell data
// "normal_force", "tangential_force" (N), "strong" and "kind" (0 pair, 1 wall),
// and field data "mean_pair_normal_force" (N). Written atomically.
void write_force_chains_vtp(const std::filesystem::path& path, const ForceChains& fc, bool binary = true);

// The coarse-grained section as a .vti image (nx x 1 x nz samples) with point
// data "displacement" (3), "displacement_magnitude", "velocity" (3),
// "weight" (kg) and "count", and field data "width" (m). Written atomically.
void write_section_vti(const std::filesystem::path& path, const SectionField& s, bool binary = true);

// A ParaView time series (.pvd). Each add() rewrites the file atomically, so
// it is valid after every step and after an interrupt.
class PvdSeries {
 public:
  struct Entry {
    double time;
    std::string file;  // relative to the .pvd's folder
    int part;
  };

  // Writes an empty collection at once. With resume, the entries of an
  // existing file are kept (continuing a run from a checkpoint).
  explicit PvdSeries(std::filesystem::path pvd_path, bool resume = false);

  // Adds a dataset; an absolute file path is stored relative to the .pvd's folder.
  void add(double time, const std::filesystem::path& file, int part = 0);

  // Keeps the first n entries (a resumed run drops the frames written after
  // its checkpoint); FileError if there are fewer.
  void keep_first(std::size_t n);
  const std::vector<Entry>& entries() const { return entries_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  void write() const;

  std::filesystem::path path_;
  std::vector<Entry> entries_;
};

}  // namespace frmdem::io
