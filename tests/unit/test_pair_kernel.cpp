// The vectorized pair law (pair_block) against the scalar one (eval_pair),
// bit for bit, on random pairs that cover every branch of the law: apart,
// both fixed, one fixed, no history, history to rotate, sticking, sliding.
#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

#include "kernel/contact/pair_eval.hpp"

namespace frmdem {
namespace {

bool same(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
bool same(const Vec3& a, const Vec3& b) { return same(a.x(), b.x()) && same(a.y(), b.y()) && same(a.z(), b.z()); }

TEST(PairKernel, BlockIsBitIdenticalToTheScalarLaw) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1), u01(0, 1);
  const std::size_t n = 400;
  std::vector<Vec3> x(n), v(n), w(n);
  std::vector<double> r(n), im(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = Vec3(u(rng), u(rng), u(rng)) * 0.01;  // 20 mm box
    v[i] = Vec3(u(rng), u(rng), u(rng)) * 0.05;
    w[i] = Vec3(u(rng), u(rng), u(rng)) * 50.0;
    r[i] = 0.0005 + 0.001 * u01(rng);
    const double m = 2790 * 4.0 / 3.0 * M_PI * r[i] * r[i] * r[i];
    im[i] = u01(rng) < 0.1 ? 0.0 : 1.0 / m;  // some fixed
  }
  // Pairs within the skin, and some far apart.
  std::vector<Index> pi, pj;
  for (Index i = 0; i < n; ++i)
    for (Index j = i + 1; j < n; ++j)
      if ((x[j] - x[i]).norm() < r[i] + r[j] + 0.0003 || u01(rng) < 0.001) {
        pi.push_back(i);
        pj.push_back(j);
      }
  const std::size_t np = pi.size();
  ASSERT_GT(np, 3 * detail::PairBlock::kSize);  // several blocks and a partial one
  std::vector<Vec3> hist(np);
  for (std::size_t k = 0; k < np; ++k) {
    const double kind = u01(rng);
    if (kind < 0.2) hist[k].setZero();                                                  // new contact
    else if (kind < 0.6) hist[k] = Vec3(u(rng), u(rng), u(rng)) * 1e-7;                 // sticks
    else if (kind < 0.9) hist[k] = Vec3(u(rng), u(rng), u(rng)) * 1e-4;                 // slides
    else hist[k] = (x[pj[k]] - x[pi[k]]).normalized() * 1e-6 + Vec3(1e-9, 0.0, 0.0);  // nearly normal
  }
  ContactConstants c = ContactConstants::from(Material{}, 0.57);
  const detail::PairState st{x.data(), v.data(), w.data(), r.data(), im.data()};
  const double dt = 2e-7;

  std::vector<Vec3> hs = hist, hb = hist;
  std::size_t touching = 0, sliding = 0, fixed_one = 0;
  for (std::size_t k0 = 0; k0 < np; k0 += detail::PairBlock::kSize) {
    const std::size_t m = std::min(detail::PairBlock::kSize, np - k0);
    detail::PairBlock blk;
    detail::pair_block(c, st, pi.data() + k0, pj.data() + k0, hb.data() + k0, m, dt, blk);
    std::size_t q = 0;
    for (std::size_t kk = 0; kk < m; ++kk) {
      const std::size_t k = k0 + kk;
      ContactResult res{Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), 0.0};
      Vec3 nrm = Vec3::Zero();
      double dist = 0;
      const bool on = detail::eval_pair<false>(c, st, pi[k], pj[k], hs[k], dt, res, nrm, &dist);
      const bool in_block = q < blk.m && std::size_t(blk.idx[q]) == kk;
      ASSERT_EQ(on, in_block) << "pair " << k;
      EXPECT_TRUE(same(hs[k], hb[k])) << "history of pair " << k;
      if (!on) continue;
      ++touching;
      sliding += res.fn > 0 && (res.force + res.fn * nrm).norm() >= 0.999999 * c.friction * res.fn;
      fixed_one += im[pi[k]] == 0 || im[pj[k]] == 0;
      EXPECT_EQ(blk.pk[q], int(pi[k]));
      EXPECT_EQ(blk.qk[q], int(pj[k]));
      EXPECT_TRUE(same(Vec3(blk.fx[q], blk.fy[q], blk.fz[q]), res.force)) << "force of pair " << k;
      EXPECT_TRUE(same(Vec3(blk.tix[q], blk.tiy[q], blk.tiz[q]), res.torque_i)) << "torque_i of pair " << k;
      EXPECT_TRUE(same(Vec3(blk.tjx[q], blk.tjy[q], blk.tjz[q]), res.torque_j)) << "torque_j of pair " << k;
      EXPECT_TRUE(same(blk.fn[q], res.fn)) << "fn of pair " << k;
      EXPECT_TRUE(same(blk.ft[q], (res.force + res.fn * nrm).norm())) << "ft of pair " << k;
      EXPECT_TRUE(same(blk.dist[q], dist)) << "distance of pair " << k;
      ++q;
    }
    EXPECT_EQ(q, blk.m);
  }
  // The sample reaches every branch it is meant to.
  EXPECT_GT(touching, 200u);
  EXPECT_GT(sliding, 20u);
  EXPECT_LT(sliding, touching - 20);
  EXPECT_GT(fixed_one, 5u);
  EXPECT_LT(touching, np - 100);
}

}  // namespace
}  // namespace frmdem
