// A bench for breakage criteria: particles with strengths, hand-set forces
// and average stresses (Eq. 6, compression positive), and what select() picks.
// Shared by tests/kinds/test_criteria.cpp and the criteria's own tests.
#pragma once
#include "frmdem_test/support.hpp"

#include <frmdem/plugin/criterion.hpp>

#include <Eigen/Geometry>

#include <cstdint>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

namespace frmdem::test {

inline std::shared_ptr<Criterion> make_criterion(const std::string& name, const std::string& yaml) {
  auto& reg = registry();
  const auto& info = reg.find(PluginKind::Criterion, name).info;
  return reg.make_criterion(name, config::validate(YAML::Load(yaml), info.params, "<test>", name));
}

// n particles of diameter d at the origin (select looks at sizes only).
inline void add(Particles& p, std::size_t n, double d) {
  for (std::size_t k = 0; k < n; ++k) {
    ParticleInit pi;
    pi.radius = d / 2;
    pi.density = 2790;
    p.add(pi);
  }
}

inline std::vector<Index> range(Index from, Index to) {
  std::vector<Index> v(to - from);
  std::iota(v.begin(), v.end(), from);
  return v;
}

inline Mat3 diag(double a, double b, double c) { return Vec3(a, b, c).asDiagonal(); }

// A fixed, general rotation: no principal axis stays on a coordinate axis.
inline Mat3 rotation() { return Eigen::AngleAxisd(0.83, Vec3(1, -2, 0.5).normalized()).toRotationMatrix(); }

inline Mat3 rotated(const Mat3& s) {
  const Mat3 r = rotation();
  return r * s * r.transpose();
}

// Antisymmetric part of the size of the stress: must be ignored by every criterion.
inline Mat3 with_spin(const Mat3& s, double w) {
  Mat3 a = Mat3::Zero();
  a(0, 1) = w, a(1, 0) = -w;
  a(1, 2) = 0.5 * w, a(2, 1) = -0.5 * w;
  return s + a;
}

struct Bench {
  Particles p;
  std::vector<double> force;
  std::vector<Mat3> stress;
};

// n particles of diameter d with strengths, and empty force/stress arrays to fill.
inline Bench particles(Criterion& c, std::size_t n, double d = 2e-3, std::uint64_t seed = 17) {
  Bench r;
  add(r.p, n, d);
  const auto idx = range(0, static_cast<Index>(n));
  c.assign_strength(r.p, idx, seed);
  r.force.assign(n, 0.0);
  r.stress.assign(n, Mat3::Zero());
  return r;
}

inline std::vector<FailingParticle> select(Criterion& c, Bench& r) {
  BreakageView view{r.p, r.force, r.stress, 0.0};
  std::vector<FailingParticle> out;
  c.select(view, out);
  return out;
}

inline std::vector<Index> indices(const std::vector<FailingParticle>& out) {
  std::vector<Index> v;
  for (const auto& f : out) v.push_back(f.index);
  return v;
}

constexpr double kEps = 1e-9;  // relative step either side of a failure surface

}  // namespace frmdem::test
