// One particle pair through the contact law, shared by the force pass and the
// local passes of breakage so that both evaluate contacts identically.
#pragma once
#include <frmdem/kernel/contact/law.hpp>
#include <frmdem/plugin/boundary.hpp>

#include <cmath>

namespace frmdem::detail {

struct PairState {
  const Vec3* x;
  const Vec3* v;
  const Vec3* w;
  const double* r;
  const double* im;
};

// nrm: unit vector from i to j. False (and history cleared) if i and j do not touch or both are fixed.
// dist_out, if given, receives the centre distance of a touching pair.
template <bool kRolling>
[[gnu::always_inline]] inline bool eval_pair(const ContactConstants& c, const PairState& s, Index i, Index j,
                                             Vec3& shear, double dt, ContactResult& res, Vec3& nrm,
                                             double* dist_out = nullptr) {
  const Vec3 d = s.x[j] - s.x[i];
  const double rs = s.r[i] + s.r[j];
  const double d2 = d.squaredNorm();
  const double minv = s.im[i] + s.im[j];
  if (d2 >= rs * rs || minv == 0) {
    shear.setZero();
    return false;
  }
  const double dist = std::sqrt(d2);
  if (dist_out) *dist_out = dist;
  const double delta = rs - dist;
  nrm = d / dist;
  const double ai = s.r[i] - 0.5 * delta, aj = s.r[j] - 0.5 * delta;
  const Vec3 vrel = s.v[i] - s.v[j] + (ai * s.w[i] + aj * s.w[j]).cross(nrm);
  const double rstar = s.r[i] * s.r[j] / rs;
  res = hertz_mindlin<kRolling>(c, nrm, delta, rstar, 1.0 / minv, ai, aj, vrel, s.w[i] - s.w[j], shear, dt);
  return true;
}

// Results of a block of pairs from pair_block, one array per component so
// that the loop computing them vectorizes. Sized to stay in L1.
struct PairBlock {
  static constexpr std::size_t kSize = 128;
  std::size_t m = 0;                          // touching pairs (not both fixed), in pair order
  int idx[kSize], pk[kSize], qk[kSize];       // their place in the block, particles i and j
  double fx[kSize], fy[kSize], fz[kSize];     // force on i
  double tix[kSize], tiy[kSize], tiz[kSize];  // torque on i
  double tjx[kSize], tjy[kSize], tjz[kSize];  // torque on j
  double fn[kSize], ft[kSize];                // normal and tangential magnitudes
  double dist[kSize];                         // centre distance
  double sx[kSize], sy[kSize], sz[kSize];     // updated history (already written back)
  double dx[kSize], dy[kSize], dz[kSize];     // x_j - x_i (the kernel's own)
  double ri[kSize], rj[kSize], minv[kSize];   // radii, sum of inverse masses (the kernel's own)
};

// eval_pair<false> of pairs (pi[k], pj[k]), k < n <= PairBlock::kSize, with
// histories shear[k] (cleared for pairs apart), bit-identical to it: the
// touching ones, compacted, in out (lane q is pair idx[q] of the block).
// pi[k], pj[k] are readable for k < valid: the pairs after the block, whose
// particles it fetches ahead (valid <= n: the block alone).
void pair_block(const ContactConstants& c, const PairState& s, const Index* pi, const Index* pj, Vec3* shear,
                std::size_t n, double dt, PairBlock& out, std::size_t valid = 0);
// True where pair_block runs vectorized (AVX2 or better); elsewhere eval_pair, which skips pairs apart, is faster.
bool pair_block_vectorized();

// Wall contact k of a boundary's batch; the history `shear` is the caller's.
[[gnu::always_inline]] inline ContactResult eval_wall(const ContactConstants& law, bool rolling, const PairState& s,
                                                      const double* m, const WallContacts& wc, std::size_t k,
                                                      Vec3& shear, double dt) {
  const Index i = wc.particle[k];
  const double delta = wc.overlap[k];
  const Vec3 nrm = -wc.normal[k];  // from the particle centre towards the wall
  const double ai = s.r[i] - 0.5 * delta;
  const Vec3 vrel = s.v[i] + (ai * s.w[i]).cross(nrm) - wc.wall_velocity[k];
  return rolling ? hertz_mindlin<true>(law, nrm, delta, s.r[i], m[i], ai, 0.0, vrel, s.w[i], shear, dt)
                 : hertz_mindlin<false>(law, nrm, delta, s.r[i], m[i], ai, 0.0, vrel, Vec3::Zero(), shear, dt);
}

}  // namespace frmdem::detail
