// The pair pass's contact law for a block of pairs, written so the compiler
// vectorizes it across the touching pairs: plain doubles, no branch in the
// law (both sides computed, then selected), the same operations in the same order as eval_pair and
// hertz_mindlin<false>, so every result is bit-identical to theirs. This file
// is compiled without FP contraction (CMakeLists), so no clone fuses a
// multiply-add that the scalar law does not; the clones differ only in width.
#include "kernel/contact/pair_eval.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

namespace frmdem::detail {

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FRMDEM_PAIR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define FRMDEM_PAIR_CLONES
#endif

namespace {

// Every array a restrict parameter: without it the compiler must assume the
// gathers (positions, radii) may alias the history stores and vectorizes nothing.
FRMDEM_PAIR_CLONES
void kernel(const ContactConstants& c, const double* __restrict x, const double* __restrict v,
            const double* __restrict w, const double* __restrict r, const double* __restrict im,
            const Index* __restrict pi, const Index* __restrict pj, double* __restrict sh, std::size_t n,
            std::size_t valid, double dt, PairBlock* __restrict outp) {
  PairBlock& out = *outp;
  const double e_star = c.e_star, g_star = c.g_star, eta = c.eta, mu = c.friction, ton = c.t_over_n;
  // Pass 1 (scalar): which pairs touch; the histories of the others are
  // cleared. Without a branch on it: whether a pair touches is close to random.
  // (AVX-512 gathers and compress here made the whole step 6 % slower.)
  std::size_t m = 0;
  for (std::size_t k = 0; k < n; ++k) {
    // j is the particle far away in memory: its position, radius, mass (and, for
    // the law, velocity and spin) are fetched 16 pairs ahead; the loop otherwise
    // waits on them pair by pair.
    if (k + 16 < valid) {
      const std::size_t a = pj[k + 16];
      __builtin_prefetch(x + 3 * a);
      __builtin_prefetch(r + a);
      __builtin_prefetch(im + a);
      __builtin_prefetch(v + 3 * a);
      __builtin_prefetch(w + 3 * a);
    }
    const std::size_t i = 3 * std::size_t(pi[k]), j = 3 * std::size_t(pj[k]);
    const double dx = x[j] - x[i], dy = x[j + 1] - x[i + 1], dz = x[j + 2] - x[i + 2];
    const double rs = r[pi[k]] + r[pj[k]];
    const double d2 = (dx * dx + dy * dy) + dz * dz;
    const double minv = im[pi[k]] + im[pj[k]];
    const bool apart = (d2 >= rs * rs) | (minv == 0);
    // A bit mask, not a select: the compiler turns a select back into a branch.
    const std::uint64_t keep = std::uint64_t(0) - std::uint64_t(!apart);
    for (int c3 = 0; c3 < 3; ++c3)
      sh[3 * k + c3] = std::bit_cast<double>(std::bit_cast<std::uint64_t>(sh[3 * k + c3]) & keep);
    out.idx[m] = static_cast<int>(k);
    out.pk[m] = static_cast<int>(pi[k]);
    out.qk[m] = static_cast<int>(pj[k]);
    // What pass 2 would otherwise gather again, kept while it is in registers.
    out.dx[m] = dx;
    out.dy[m] = dy;
    out.dz[m] = dz;
    out.ri[m] = r[pi[k]];
    out.rj[m] = r[pj[k]];
    out.minv[m] = minv;
    m += !apart;
  }
  out.m = m;
  const int* __restrict idx = out.idx;
  const int* __restrict pks = out.pk;
  const int* __restrict qks = out.qk;
  // Pass 2 (vectorized): the law of the touching pairs, q-th into lane q.
  for (std::size_t q = 0; q < m; ++q) {
    // Signed 32-bit indices: what the gather instructions take (particle counts are far below 2^31 / 3).
    const int pk = pks[q], qk = qks[q], h = 3 * idx[q];
    const int i = 3 * pk, j = 3 * qk;
    const double ri = out.ri[q], rj = out.rj[q];
    const double dx = out.dx[q], dy = out.dy[q], dz = out.dz[q];
    const double rs = ri + rj;
    const double d2 = (dx * dx + dy * dy) + dz * dz;
    const double minv = out.minv[q];
    const double dist = std::sqrt(d2);
    const double delta = rs - dist;
    const double nx = dx / dist, ny = dy / dist, nz = dz / dist;
    const double ai = ri - 0.5 * delta, aj = rj - 0.5 * delta;
    // vrel = v_i - v_j + (a_i w_i + a_j w_j) x n
    const double ux = ai * w[i] + aj * w[j], uy = ai * w[i + 1] + aj * w[j + 1], uz = ai * w[i + 2] + aj * w[j + 2];
    const double vx = (v[i] - v[j]) + (uy * nz - uz * ny);
    const double vy = (v[i + 1] - v[j + 1]) + (uz * nx - ux * nz);
    const double vz = (v[i + 2] - v[j + 2]) + (ux * ny - uy * nx);
    const double rstar = ri * rj / rs;
    const double mstar = 1.0 / minv;
    // hertz_mindlin<false>
    const double a = std::sqrt(rstar * delta);
    const double sn = 2.0 * e_star * a;
    const double st = 8.0 * g_star * a;
    const double vn = (vx * nx + vy * ny) + vz * nz;
    const double tx = vx - vn * nx, ty = vy - vn * ny, tz = vz - vn * nz;
    const double cn = eta * std::sqrt((2.0 / 3.0) * mstar * sn);
    double fn = (2.0 / 3.0) * sn * delta + cn * vn;
    fn = fn < 0 ? 0.0 : fn;
    double xx = sh[h], xy = sh[h + 1], xz = sh[h + 2];
    const double xi2 = (xx * xx + xy * xy) + xz * xz;
    {
      const double dn = (xx * nx + xy * ny) + xz * nz;
      const double px = xx - dn * nx, py = xy - dn * ny, pz = xz - dn * nz;
      const double p2 = (px * px + py * py) + pz * pz;
      const double sc = std::sqrt(xi2 / p2);
      const double qx = px * sc, qy = py * sc, qz = pz * sc;
      const bool rot = xi2 > 0, keep = p2 > 0;
      xx = rot ? (keep ? qx : px) : xx;
      xy = rot ? (keep ? qy : py) : xy;
      xz = rot ? (keep ? qz : pz) : xz;
    }
    xx = xx + tx * dt;
    xy = xy + ty * dt;
    xz = xz + tz * dt;
    const double ct = cn * ton;
    double fx = -st * xx - ct * tx, fy = -st * xy - ct * ty, fz = -st * xz - ct * tz;
    const double ft2 = (fx * fx + fy * fy) + fz * fz;
    const double limit = mu * fn;
    {
      const bool slide = ft2 > limit * limit;
      const double sc = limit / std::sqrt(ft2);
      const double gx = fx * sc, gy = fy * sc, gz = fz * sc;
      const bool spring = st > 0;
      const double ex = -gx / st, ey = -gy / st, ez = -gz / st;
      const double hx = spring ? ex : 0.0, hy = spring ? ey : 0.0, hz = spring ? ez : 0.0;
      fx = slide ? gx : fx;
      fy = slide ? gy : fy;
      fz = slide ? gz : fz;
      xx = slide ? hx : xx;
      xy = slide ? hy : xy;
      xz = slide ? hz : xz;
    }
    const double Fx = fx - fn * nx, Fy = fy - fn * ny, Fz = fz - fn * nz;
    const double cx = ny * fz - nz * fy, cy = nz * fx - nx * fz, cz = nx * fy - ny * fx;
    const double gx = Fx + fn * nx, gy = Fy + fn * ny, gz = Fz + fn * nz;
    out.fx[q] = Fx;
    out.fy[q] = Fy;
    out.fz[q] = Fz;
    out.tix[q] = ai * cx;
    out.tiy[q] = ai * cy;
    out.tiz[q] = ai * cz;
    out.tjx[q] = aj * cx;
    out.tjy[q] = aj * cy;
    out.tjz[q] = aj * cz;
    out.fn[q] = fn;
    out.ft[q] = std::sqrt((gx * gx + gy * gy) + gz * gz);
    out.dist[q] = dist;
    out.sx[q] = xx;
    out.sy[q] = xy;
    out.sz[q] = xz;
  }
  // Pass 3: the updated histories back (AVX2 has no scatter).
  for (std::size_t q = 0; q < m; ++q) {
    const std::size_t h = 3 * std::size_t(idx[q]);
    sh[h] = out.sx[q];
    sh[h + 1] = out.sy[q];
    sh[h + 2] = out.sz[q];
  }
}

}  // namespace

void pair_block(const ContactConstants& c, const PairState& s, const Index* pi, const Index* pj, Vec3* shear,
                std::size_t n, double dt, PairBlock& out, std::size_t valid) {
  kernel(c, s.x->data(), s.v->data(), s.w->data(), s.r, s.im, pi, pj, shear->data(), n, std::max(n, valid), dt, &out);
}

bool pair_block_vectorized() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
#else
  return false;
#endif
}

}  // namespace frmdem::detail
