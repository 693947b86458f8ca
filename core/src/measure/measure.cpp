#include <frmdem/measure/measure.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace frmdem {

ContactFabric contact_fabric(const Simulation& sim, double volume) {
  ContactFabric out;
  const Particles& p = sim.particles;
  const NeighborList& nb = sim.neighbors;
  const std::size_t n = p.size();
  std::vector<std::uint32_t> count(n, 0);
  Mat3 s = Mat3::Zero();
  if (!sim.pair_forces_recorded() && sim.pair_contacts() > 0)
    throw std::logic_error("contact_fabric needs the pair forces: call record_pair_forces(true) before the step");
  const auto& pf = sim.pair_force();
  for (std::size_t k = 0; k < nb.size(); ++k) {
    if (!nb.touching[k]) continue;
    const Index i = nb.pi[k], j = nb.pj[k];
    // Both particles' terms together: -(x_j - x_i) (x) f_i with f_i the force on i.
    const Vec3 l = p.pos[j] - p.pos[i];
    s -= l * pf[k].transpose();
    ++count[i];
    ++count[j];
    ++out.pair_contacts;
  }
  for (std::size_t b = 0; b < sim.boundary_count(); ++b) {
    const WallContacts& wc = sim.wall_contacts(b);
    for (std::size_t k = 0; k < wc.size(); ++k) {
      const Index i = wc.particle[k];
      // The contact point on the wall surface (r - delta from the centre): then
      // the sum is exactly the boundaries' sum x_c (x) f in equilibrium.
      const Vec3 arm = -(p.radius[i] - wc.overlap[k]) * wc.normal[k];
      s -= arm * wc.force[k].transpose();
      ++out.wall_contacts;
    }
  }
  out.stress = volume > 0 ? Mat3(0.5 * (s + s.transpose()) / volume) : Mat3::Zero();
  std::size_t n0 = 0, n1 = 0;
  for (auto c : count) {
    n0 += c == 0;
    n1 += c == 1;
  }
  out.rattlers = n0 + n1;
  out.coordination = n ? 2.0 * out.pair_contacts / n : 0.0;
  const double active = static_cast<double>(n) - n0 - n1;
  out.mechanical_coordination = active > 0 ? (2.0 * out.pair_contacts - n1) / active : 0.0;
  return out;
}

StressInvariants invariants(const Mat3& s) {
  StressInvariants r;
  Eigen::SelfAdjointEigenSolver<Mat3> es(s, Eigen::EigenvaluesOnly);
  const Vec3 ev = es.eigenvalues();  // ascending
  r.principal = Vec3(ev[2], ev[1], ev[0]);
  r.p = s.trace() / 3;
  const Mat3 dev = s - r.p * Mat3::Identity();
  r.q = std::sqrt(1.5 * (dev.array() * dev.array()).sum());
  return r;
}

double solid_volume(const Particles& p) {
  double v = 0;
  for (double r : p.radius) v += sphere_volume(r);
  return v;
}

double mass_median_diameter(const Particles& p) {
  if (p.empty()) return 0;
  std::vector<Index> order(p.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](Index a, Index b) { return p.radius[a] < p.radius[b]; });
  const double total = std::accumulate(p.mass.begin(), p.mass.end(), 0.0);
  double acc = 0;
  double prev_d = 2 * p.radius[order[0]], prev_f = 0;
  for (Index i : order) {
    acc += p.mass[i];
    const double f = acc / total, d = 2 * p.radius[i];
    if (f >= 0.5) return f == prev_f ? d : prev_d + (d - prev_d) * (0.5 - prev_f) / (f - prev_f);
    prev_d = d;
    prev_f = f;
  }
  return 2 * p.radius[order.back()];
}

std::vector<double> grading_passing(const Particles& p, const std::vector<double>& sizes, double reference_mass) {
  std::vector<double> out(sizes.size(), 0.0);
  const double present = std::accumulate(p.mass.begin(), p.mass.end(), 0.0);
  const double total = reference_mass > 0 ? reference_mass : present;
  if (total <= 0) return out;
  std::vector<std::pair<double, double>> dm(p.size());  // (diameter, mass), by diameter
  for (std::size_t i = 0; i < p.size(); ++i) dm[i] = {2 * p.radius[i], p.mass[i]};
  std::sort(dm.begin(), dm.end());
  const double lost = total - present;  // fines: below every sieve
  double acc = 0;
  std::size_t i = 0;
  for (std::size_t k = 0; k < sizes.size(); ++k) {
    if (k > 0 && sizes[k] < sizes[k - 1]) throw std::invalid_argument("grading_passing: sieve sizes must ascend");
    while (i < dm.size() && dm[i].first <= sizes[k]) acc += dm[i++].second;
    out[k] = (lost + acc) / total;
  }
  return out;
}

double breakage_potential(const Particles& p, double reference_mass, double cutoff) {
  double sum = 0, present = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    present += p.mass[i];
    const double d = 2 * p.radius[i];
    if (d > cutoff) sum += p.mass[i] * std::log10(d / cutoff);
  }
  const double total = reference_mass > 0 ? reference_mass : present;
  return total > 0 ? sum / total : 0.0;
}

std::vector<double> default_sieves(double max_diameter) {
  std::vector<double> s;
  for (int k = 0;; ++k) {
    const double d = 1e-5 * std::pow(10.0, k / 10.0);
    s.push_back(d);
    if (d >= max_diameter * (1 - 1e-12)) break;
  }
  s.push_back(kHardinCutoff);
  std::sort(s.begin(), s.end());
  return s;
}

std::vector<std::uint64_t> generation_counts(const Particles& p) {
  std::vector<std::uint64_t> c;
  for (const auto g : p.generation) {
    if (g >= c.size()) c.resize(g + 1, 0);
    ++c[g];
  }
  return c;
}

}  // namespace frmdem
