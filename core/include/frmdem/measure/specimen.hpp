// The triaxial specimen: the volume two platens and a lateral boundary
// enclose (axis z), its strains, stresses and void ratio.
#pragma once
#include <frmdem/measure/measure.hpp>
#include <frmdem/kernel/simulation.hpp>

#include <string>
#include <vector>

namespace frmdem {

// Which boundaries make the specimen.
struct SpecimenSpec {
  bool given = false;
  std::size_t bottom = 0, top = 0, lateral = 0;  // boundary indices
};

struct SpecimenGeometry {
  double height = 0;  // |z_top - z_bottom|, m
  double radius = 0;  // of the lateral boundary, m
  double volume = 0;  // enclosed (the membrane's own, or pi R^2 H), m^3
};

// Everything timeseries.csv gets for a specimen, compression positive.
struct SpecimenRow {
  double axial_strain = 0, volumetric_strain = 0, void_ratio = 0;
  double sigma_1 = 0, sigma_3 = 0, stress_ratio = 0;  // boundary stresses; (s1 - s3) / s3
  double p_boundary = 0, q_boundary = 0;               // (s1 + 2 s3) / 3, s1 - s3
  Mat3 love_weber = Mat3::Zero();
  double p = 0, q = 0, q_over_p = 0;                   // of the Love-Weber tensor
  double coordination = 0, mechanical_coordination = 0;
  double rattlers = 0;
  double axial_rate = 0, inertial_number = 0;  // rate d50 sqrt(rho / p_boundary)
};

class SpecimenProbe {
 public:
  SpecimenProbe() = default;
  explicit SpecimenProbe(const SpecimenSpec& s) : spec_(s) {}

  SpecimenGeometry geometry(const Simulation& sim) const;
  // Strains count from here (the start of a stage).
  void set_reference(const Simulation& sim);
  SpecimenRow measure(const Simulation& sim) const;
  // Only the axial strain: cheap enough for a stop check every step.
  double measure_axial_strain(const Simulation& sim) const {
    return h0_ > 0 ? (h0_ - geometry(sim).height) / h0_ : 0.0;
  }
  double void_ratio(const Simulation& sim) const;

  static std::vector<std::string> columns();
  static void append(const SpecimenRow& r, std::vector<double>& out);

  double d50() const { return d50_; }
  double reference_height() const { return h0_; }
  double reference_volume() const { return v0_; }
  // Restart: the reference of a stage begun before the checkpoint.
  void set_reference_values(double h0, double v0, double d50) { h0_ = h0, v0_ = v0, d50_ = d50; }

 private:
  SpecimenSpec spec_;
  double h0_ = 0, v0_ = 0, d50_ = 0;
};

}  // namespace frmdem
