#include <frmdem/kernel/contact/law.hpp>

#include <cmath>
#include <mutex>
#include <stdexcept>
#include <map>

namespace frmdem {

double restitution_for_damping(double eta) {
  // u'' = -max(0, u^(3/2) + eta u^(1/4) u'), u(0) = 0, u'(0) = 1; RK4 until u < 0.
  auto acc = [eta](double u, double v) {
    if (u <= 0) return 0.0;
    const double f = std::pow(u, 1.5) + eta * std::pow(u, 0.25) * v;
    return f > 0 ? -f : 0.0;
  };
  // The undamped contact lasts 3.2181 dimensionless time units; 20000 steps resolve it to ~1e-9.
  const double h = 3.2181 / 20000.0;
  double u = 0, v = 1;
  for (int k = 0; k < 2000000; ++k) {
    const double k1u = v, k1v = acc(u, v);
    const double k2u = v + 0.5 * h * k1v, k2v = acc(u + 0.5 * h * k1u, v + 0.5 * h * k1v);
    const double k3u = v + 0.5 * h * k2v, k3v = acc(u + 0.5 * h * k2u, v + 0.5 * h * k2v);
    const double k4u = v + h * k3v, k4v = acc(u + h * k3u, v + h * k3v);
    const double un = u + h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u);
    const double vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (un < 0 && k > 0) {
      // Linear interpolation of the velocity at u = 0 (the free flight has constant velocity).
      return -vn;
    }
    u = un;
    v = vn;
    if (u > 0 && v < 0 && acc(u, v) == 0.0) return -v;  // force vanished: it flies off at v
  }
  return 0.0;  // never left the contact: fully damped
}

double damping_for_restitution(double e) {
  if (!(e > 0 && e <= 1)) throw std::invalid_argument("coefficient of restitution must be in (0, 1]");
  if (e == 1) return 0;
  static std::mutex mu;
  static std::map<double, double> cache;
  std::lock_guard lock(mu);
  if (auto it = cache.find(e); it != cache.end()) return it->second;
  double lo = 0, hi = 1;
  while (restitution_for_damping(hi) > e) hi *= 2;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (restitution_for_damping(mid) > e ? lo : hi) = mid;
  }
  const double eta = 0.5 * (lo + hi);
  cache[e] = eta;
  return eta;
}

}  // namespace frmdem
