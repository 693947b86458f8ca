// Packing files (CSV, what a run leaves and another starts from) and bench
// scenes (x y z r per line).
#pragma once
#include <frmdem/kernel/particles.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <string_view>

namespace frmdem::io {

// ---- Packing files -----------------------------------------------------

// Column header of a packing file, in order.
inline constexpr std::string_view kPackingHeader =
    "id,x,y,z,radius,density,material,vx,vy,vz,wx,wy,wz,parent,generation,strength,flags";

// Writes the particles as a packing file (CSV): '# key: value' lines for meta,
// then kPackingHeader and one row per particle, numbers in round-trip
// precision. Adds the keys "format", "particles" and "next_id" (reserved),
// and "frmdem_version" unless meta has it. Parent kNoId is written as -1.
// Keys must be non-empty without ':' or line breaks; values without line
// breaks or surrounding blanks (they would not read back the same).
void write_packing(const std::filesystem::path& path, const Particles& p,
                   const std::map<std::string, std::string>& meta = {});

// Reads a packing file: read_packing(write_packing(p)) has bit-identical
// positions, velocities, spins, radii, densities, strengths, ids, parents,
// generations, materials and flags; pos0 = pos and mass follows from radius
// and density. The "next_id" key, when present, restores the id counter.
// Errors are FileErrors naming path:line and what was expected.
Particles read_packing(const std::filesystem::path& path,
                       std::map<std::string, std::string>* meta = nullptr);

// Reads a bench scene: one sphere a line, "x y z r" in metres separated by
// blanks, '#' starts a comment. Ids follow the file order from 0; all
// particles get the given density and are at rest.
Particles read_xyzr(const std::filesystem::path& path, double density);

}  // namespace frmdem::io
