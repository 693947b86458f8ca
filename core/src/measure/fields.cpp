// Force chains and the coarse-grained section, for the VTK writers.
// Run only when an output frame asks for them, never inside the force pass.
#include <frmdem/measure/fields.hpp>
#include <frmdem/kernel/simulation.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace frmdem {

void ForceChains::clear() {
  points.clear();
  a.clear();
  b.clear();
  normal_force.clear();
  tangential_force.clear();
  strong.clear();
  kind.clear();
  pairs = walls = 0;
  mean_pair_normal_force = 0;
}

void gather_force_chains(const Simulation& sim, ForceChains& out) {
  out.clear();
  const Particles& p = sim.particles;
  const NeighborList& nb = sim.neighbors;
  const std::vector<double>& fn = sim.pair_fn();
  const std::vector<double>& ft = sim.pair_ft();
  if (fn.size() != nb.size() || ft.size() != nb.size())
    throw std::logic_error(fmt::format("gather_force_chains: {} pair forces for {} pairs (no force pass since the "
                                       "last neighbour change)",
                                       fn.size(), nb.size()));
  const std::size_t n = p.size();
  std::size_t touching = 0, walls = 0;
  for (auto t : nb.touching) touching += t;
  for (std::size_t k = 0; k < sim.boundary_count(); ++k) walls += sim.wall_contacts(k).size();
  const std::size_t lines = touching + walls;
  out.points.reserve(n + walls);
  for (auto* v : {&out.a, &out.b}) v->reserve(lines);
  out.normal_force.reserve(lines);
  out.tangential_force.reserve(lines);
  out.strong.reserve(lines);
  out.kind.reserve(lines);

  out.points.assign(p.pos.begin(), p.pos.end());
  double sum = 0;
  for (std::size_t k = 0; k < nb.size(); ++k) {
    if (!nb.touching[k]) continue;
    out.a.push_back(static_cast<std::uint32_t>(nb.pi[k]));
    out.b.push_back(static_cast<std::uint32_t>(nb.pj[k]));
    out.normal_force.push_back(fn[k]);
    out.tangential_force.push_back(ft[k]);
    out.kind.push_back(0);
    sum += fn[k];
  }
  out.pairs = out.a.size();
  out.mean_pair_normal_force = out.pairs ? sum / static_cast<double>(out.pairs) : 0.0;
  for (std::size_t bi = 0; bi < sim.boundary_count(); ++bi) {
    const WallContacts& wc = sim.wall_contacts(bi);
    for (std::size_t k = 0; k < wc.size(); ++k) {
      const Index i = wc.particle[k];
      const Vec3& nrm = wc.normal[k];  // from the wall into the particle
      // The kernel stores the force on the particle: its normal part pushes along nrm.
      const Vec3& f = k < wc.force.size() ? wc.force[k] : Vec3::Zero().eval();
      const double fnw = std::max(0.0, f.dot(nrm));
      out.a.push_back(static_cast<std::uint32_t>(i));
      out.b.push_back(static_cast<std::uint32_t>(out.points.size()));
      out.points.push_back(p.pos[i] - (p.radius[i] - wc.overlap[k]) * nrm);
      out.normal_force.push_back(fnw);
      out.tangential_force.push_back((f - f.dot(nrm) * nrm).norm());
      out.kind.push_back(1);
    }
  }
  out.walls = out.a.size() - out.pairs;
  const double mean = out.mean_pair_normal_force;
  for (std::size_t c = 0; c < out.size(); ++c)
    out.strong.push_back(out.pairs > 0 && out.normal_force[c] > mean ? 1 : 0);
}

double mean_diameter(const Particles& p) {
  if (p.empty()) return 0;
  double s = 0;
  for (double r : p.radius) s += 2 * r;
  return s / static_cast<double>(p.size());
}

void coarse_grain_section(const Particles& p, double axis_x, double plane_y, const SectionSettings& s,
                          SectionField& out) {
  const double h = s.spacing, w = s.width;
  if (!(h > 0) || !(w > 0) || !std::isfinite(h) || !std::isfinite(w))
    throw std::invalid_argument(fmt::format("coarse_grain_section: spacing {} and width {} must be positive", h, w));
  out.axis_x = axis_x;
  out.plane_y = plane_y;
  out.spacing = h;
  out.width = w;
  // Samples on integer multiples of h (x from the axis), so frames of a run share a grid.
  double xlo = axis_x, xhi = axis_x, zlo = 0, zhi = 0;
  if (!p.empty()) {
    xlo = zlo = 1e300;
    xhi = zhi = -1e300;
    for (std::size_t q = 0; q < p.size(); ++q) {
      xlo = std::min(xlo, p.pos[q].x() - p.radius[q]);
      xhi = std::max(xhi, p.pos[q].x() + p.radius[q]);
      zlo = std::min(zlo, p.pos[q].z() - p.radius[q]);
      zhi = std::max(zhi, p.pos[q].z() + p.radius[q]);
    }
  }
  const double i_lo = std::floor((xlo - axis_x) / h), i_hi = std::ceil((xhi - axis_x) / h);
  const double k_lo = std::floor(zlo / h), k_hi = std::ceil(zhi / h);
  const double samples = (i_hi - i_lo + 1) * (k_hi - k_lo + 1);
  if (!(samples <= 1e8))
    throw std::invalid_argument(fmt::format("coarse_grain_section: spacing {} m gives {:.3g} samples; choose a "
                                            "larger spacing", h, samples));
  out.nx = static_cast<int>(i_hi - i_lo + 1);
  out.nz = static_cast<int>(k_hi - k_lo + 1);
  out.x0 = axis_x + i_lo * h;
  out.z0 = k_lo * h;
  const std::size_t ns = static_cast<std::size_t>(out.nx) * static_cast<std::size_t>(out.nz);
  out.displacement.assign(ns, Vec3::Zero());
  out.velocity.assign(ns, Vec3::Zero());
  out.weight.assign(ns, 0.0);
  out.count.assign(ns, 0);

  // Each particle near the plane spreads onto the samples within w, in index
  // order: the sums do not depend on threads.
  for (std::size_t q = 0; q < p.size(); ++q) {
    const Vec3& x = p.pos[q];
    const double dy = x.y() - plane_y;
    if (!(std::abs(dy) < w)) continue;
    const int i0 = std::max(0, static_cast<int>(std::ceil((x.x() - w - out.x0) / h)));
    const int i1 = std::min(out.nx - 1, static_cast<int>(std::floor((x.x() + w - out.x0) / h)));
    const int k0 = std::max(0, static_cast<int>(std::ceil((x.z() - w - out.z0) / h)));
    const int k1 = std::min(out.nz - 1, static_cast<int>(std::floor((x.z() + w - out.z0) / h)));
    const Vec3 u = x - p.pos0[q];
    const double m = p.mass[q];
    for (int k = k0; k <= k1; ++k) {
      const double dz = out.z0 + k * h - x.z();
      for (int i = i0; i <= i1; ++i) {
        const double dx = out.x0 + i * h - x.x();
        const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
        if (!(r < w)) continue;
        const double mw = m * (1 - r / w);
        const std::size_t c = static_cast<std::size_t>(i) + static_cast<std::size_t>(out.nx) * k;
        out.weight[c] += mw;
        out.displacement[c] += mw * u;
        out.velocity[c] += mw * p.vel[q];
        ++out.count[c];
      }
    }
  }
  for (std::size_t c = 0; c < ns; ++c) {
    if (out.weight[c] <= 0) continue;
    out.displacement[c] /= out.weight[c];
    out.velocity[c] /= out.weight[c];
  }
}

}  // namespace frmdem
