#include <frmdem/run/generate.hpp>
#include <frmdem/kernel/random.hpp>

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <numeric>
#include <stdexcept>
#include <unordered_map>

namespace frmdem {

void Grading::check() const {
  if (sizes.size() < 2 || sizes.size() != passing.size())
    throw std::invalid_argument(fmt::format("a grading needs at least two sieve sizes and one passing value per size "
                                            "(got {} sizes, {} passing values)",
                                            sizes.size(), passing.size()));
  for (std::size_t k = 0; k < sizes.size(); ++k) {
    if (!(sizes[k] > 0)) throw std::invalid_argument("sieve sizes must be positive");
    if (k > 0 && !(sizes[k] > sizes[k - 1])) throw std::invalid_argument("sieve sizes must increase");
    if (passing[k] < 0 || passing[k] > 1) throw std::invalid_argument("percent passing must be within 0-100 %");
    if (k > 0 && passing[k] < passing[k - 1]) throw std::invalid_argument("percent passing must not decrease");
  }
  if (passing.front() != 0 || passing.back() != 1)
    throw std::invalid_argument("percent passing must start at 0 % and end at 100 %");
}

double Grading::sample(double u_interval, double u_position) const {
  // Number weight of interval k: mass fraction / mean particle mass, with mass
  // uniform in d on [a, b]: n ~ dm * int d^-3 dd / (b - a).
  const std::size_t m = sizes.size() - 1;
  std::vector<double> w(m);
  for (std::size_t k = 0; k < m; ++k) {
    const double a = sizes[k], b = sizes[k + 1], dm = passing[k + 1] - passing[k];
    w[k] = dm * 0.5 * (1 / (a * a) - 1 / (b * b)) / (b - a);
  }
  const double total = std::accumulate(w.begin(), w.end(), 0.0);
  double acc = 0;
  std::size_t k = 0;
  for (; k < m; ++k) {
    acc += w[k] / total;
    if (u_interval < acc) break;  // only reached inside an interval of non-zero weight
  }
  if (k == m) {  // rounding at u close to 1: the last interval with weight
    k = m - 1;
    while (w[k] == 0 && k > 0) --k;
  }
  // Inverse of the CDF of d^-3 on [a, b].
  const double a = sizes[k], b = sizes[k + 1];
  const double ia = 1 / (a * a), ib = 1 / (b * b);
  return 1 / std::sqrt(ia - u_position * (ia - ib));
}

double Grading::passing_of(const std::vector<double>& d, double size) {
  double below = 0, total = 0;
  for (double x : d) {
    const double m = x * x * x;
    total += m;
    if (x <= size) below += m;
  }
  return total > 0 ? below / total : 0.0;
}

void generate_particles(const GenerateSpec& s, Particles& p) {
  s.grading.check();
  std::vector<double> diam(s.count);
  for (std::size_t k = 0; k < s.count; ++k) {
    CounterRng rng(s.seed, 0x5eed0000ULL + k);
    const double u1 = rng.uniform();
    diam[k] = s.grading.sample(u1, rng.uniform());
  }
  for (double& d : diam) d *= s.scale;
  std::sort(diam.begin(), diam.end(), std::greater<>());
  const double rmax = s.count ? diam.front() / 2 : 0;

  // A uniform hash grid with cells of the largest diameter holds what is placed.
  const double cell = 2 * rmax;
  std::unordered_map<std::uint64_t, std::vector<Index>> grid;
  auto key = [&](long ix, long iy, long iz) {
    return (static_cast<std::uint64_t>(ix + (1 << 20)) << 42) | (static_cast<std::uint64_t>(iy + (1 << 20)) << 21) |
           static_cast<std::uint64_t>(iz + (1 << 20));
  };
  std::vector<Vec3> placed;
  std::vector<double> placed_r;
  placed.reserve(s.count);
  const Region& g = s.region;
  for (std::size_t k = 0; k < s.count; ++k) {
    const double r = diam[k] / 2;
    CounterRng rng(s.seed, 0x9ace0000ULL + k);
    bool ok = false;
    for (int attempt = 0; attempt < s.attempts && !ok; ++attempt) {
      Vec3 x;
      if (g.shape == Region::Shape::Cylinder) {
        const double reach = g.radius - r;
        if (reach <= 0 || g.z_max - g.z_min < 2 * r)
          throw std::runtime_error(fmt::format("a particle of diameter {:.4g} m does not fit in the region", 2 * r));
        const double rho = reach * std::sqrt(rng.uniform()), phi = 2 * M_PI * rng.uniform();
        x = Vec3(g.center.x() + rho * std::cos(phi), g.center.y() + rho * std::sin(phi),
                 rng.uniform(g.z_min + r, g.z_max - r));
      } else {
        x = Vec3(rng.uniform(g.lo.x() + r, g.hi.x() - r), rng.uniform(g.lo.y() + r, g.hi.y() - r),
                 rng.uniform(g.lo.z() + r, g.hi.z() - r));
      }
      const long ix = std::lround(std::floor(x.x() / cell)), iy = std::lround(std::floor(x.y() / cell)),
                 iz = std::lround(std::floor(x.z() / cell));
      ok = true;
      for (long a = -1; a <= 1 && ok; ++a)
        for (long b = -1; b <= 1 && ok; ++b)
          for (long c = -1; c <= 1 && ok; ++c) {
            auto it = grid.find(key(ix + a, iy + b, iz + c));
            if (it == grid.end()) continue;
            for (Index q : it->second) {
              const double rr = r + placed_r[q];
              if ((placed[q] - x).squaredNorm() < rr * rr) { ok = false; break; }
            }
          }
      if (ok) {
        grid[key(ix, iy, iz)].push_back(static_cast<Index>(placed.size()));
        placed.push_back(x);
        placed_r.push_back(r);
      }
    }
    if (!ok)
      throw std::runtime_error(fmt::format("placed only {} of {} particles in the region without overlap after {} "
                                           "tries each; make the region larger",
                                           placed.size(), s.count, s.attempts));
  }
  p.reserve(p.size() + placed.size());
  for (std::size_t k = 0; k < placed.size(); ++k) {
    ParticleInit pi;
    pi.pos = placed[k];
    pi.radius = placed_r[k];
    pi.density = s.density;
    p.add(pi);
  }
}

}  // namespace frmdem
