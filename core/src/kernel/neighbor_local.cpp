// The neighbour list between builds: the skin test, the particles past their
// skin and their refresh, and the local insertions of breakage (see
// neighbor.hpp). Each update costs about the updated particles' neighbours.
#include "kernel/neighbor_grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace frmdem {

using namespace detail::grid;

bool NeighborList::stale(const Particles& p) const {
  if (builds_ == 0 || !(skin_ > 0) || skin_ != skin_at_build_) return true;
  const std::size_t n = p.size();
  if (n != id_at_build_.size()) return true;
  return n > 0 && std::memcmp(p.id.data(), id_at_build_.data(), n * sizeof(Id)) != 0;
}

namespace {
// A pair is safe while the skin covers both members' displacement plus radius
// growth, i.e. while each particle's share stays within skin/2.
struct PastSkin {
  const Vec3* x;
  const Vec3* x0;
  const double* r;
  const double* r0;
  double half, half2;
  bool operator()(std::size_t i) const {
    const double d2 = (x[i] - x0[i]).squaredNorm();
    const double growth = r[i] - r0[i];
    // Negated so that NaN positions also rebuild (and fail loudly there).
    return growth > 0 ? !(std::sqrt(d2) + growth <= half) : !(d2 <= half2);
  }
};
}  // namespace

bool NeighborList::needs_rebuild(const Particles& p) const {
  if (stale(p)) return true;
  const std::size_t n = p.size();
  if (n == 0) return false;
  const double half = 0.5 * skin_;
  const PastSkin moved{p.pos.data(), pos_at_build_.data(), p.radius.data(), radius_at_build_.data(), half, half * half};
  if (threads_ > 1 && n >= skin_test_min_) {
    // On the integrator's static halves: each thread reads the positions it
    // has just written. Read by the main thread alone, every line of the
    // other half had to be taken back by its core on the next drift (which
    // took the second thread 4x the first one's time: 0.240 s against 0.062 s
    // over 1000 steps of cylinder30k).
    bool any = false;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(|| : any)
    for (std::size_t i = 0; i < n; ++i) any = any || moved(i);
    return any;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (moved(i)) return true;
  return false;
}

std::size_t NeighborList::past_skin(const Particles& p, std::vector<Index>& out) const {
  out.clear();
  const std::size_t n = p.size();
  const double half = 0.5 * skin_;
  const PastSkin moved{p.pos.data(), pos_at_build_.data(), p.radius.data(), radius_at_build_.data(), half, half * half};
  if (threads_ > 1 && n >= skin_test_min_) {
    // Each thread its static half (as needs_rebuild), joined in thread order:
    // ascending, the same list with any thread count.
    // Kept between calls: this runs every step.
    std::vector<std::vector<Index>>& part = past_part_;
    part.resize(threads_);
    for (auto& v : part) v.clear();
#pragma omp parallel num_threads(threads_)
    {
      std::vector<Index>& mine = part[omp_get_thread_num()];
#pragma omp for schedule(static)
      for (std::size_t i = 0; i < n; ++i)
        if (moved(i)) mine.push_back(static_cast<Index>(i));
    }
    for (const auto& v : part) out.insert(out.end(), v.begin(), v.end());
    return out.size();
  }
  for (std::size_t i = 0; i < n; ++i)
    if (moved(i)) out.push_back(static_cast<Index>(i));
  return out.size();
}

void NeighborList::refresh(const Particles& p, std::span<const Index> which) {
  std::vector<double>& reach = refresh_reach_;
  reach.resize(which.size());
  // The reference radius never shrinks: it may cover growth still to come.
  for (std::size_t k = 0; k < which.size(); ++k) reach[k] = std::max(p.radius[which[k]], radius_at_build_[which[k]]);
  insert_local(p, which, reach);
}

void NeighborList::candidates(const Vec3& x, double r, std::vector<Index>& out) const {
  if (builds_ == 0) throw std::logic_error("neighbor candidates before the first build");
  const Scratch& sc = *scratch_;
  const Sphere q{x[0], x[1], x[2], r};
  // Every level is searched as a coarser one: the query may be finer than all of them.
  auto emit = [&](Index j) {
    if (!fresh_flag_[j]) out.push_back(j);
  };
  for (const Level& L : sc.levels) search_coarser_level(L, sc.sorted.data(), sc.sorted_idx.data(), q, skin_, emit);
  for (const Index f : fresh_) {
    const double cut = r + radius_at_build_[f] + skin_;
    if ((x - pos_at_build_[f]).squaredNorm() < cut * cut) out.push_back(f);
  }
}

bool NeighborList::has_pair(Index a, Index b) const {
  const Index lo = std::min(a, b), hi = std::max(a, b);
  if (local_keys_.count((std::uint64_t(lo) << 32) | hi)) return true;
  // A built pair is in both members' incidence lists: scan the one that has a list.
  const Index s = a < built_particles_ ? a : b, o = s == a ? b : a;
  if (s >= built_particles_) return false;
  for (std::uint32_t q = inc_offset[s]; q < inc_offset[s + 1]; ++q) {
    const std::uint32_t k = inc[q] >> 1;
    if (((inc[q] & 1u) ? pi[k] : pj[k]) == o) return true;
  }
  return false;
}

void NeighborList::insert_local(const Particles& p, std::span<const Index> which, std::span<const double> reach) {
  if (builds_ == 0) throw std::logic_error("local neighbour update before the first build");
  if (reach.size() != which.size()) throw std::invalid_argument("insert_local: one reach per particle");
  for (std::size_t k = 0; k < which.size(); ++k) {
    const Index d = which[k];
    if (d == id_at_build_.size()) {
      pos_at_build_.push_back(p.pos[d]);
      radius_at_build_.push_back(reach[k]);
      id_at_build_.push_back(p.id[d]);
      fresh_flag_.push_back(0);
      inc_offset.push_back(inc_offset.back());  // no built pairs
    } else if (d > id_at_build_.size()) {
      throw std::invalid_argument("insert_local: appended particles must come in index order");
    } else {
      pos_at_build_[d] = p.pos[d];
      radius_at_build_[d] = reach[k];
      id_at_build_[d] = p.id[d];
    }
    if (!fresh_flag_[d]) {
      fresh_flag_[d] = 1;
      fresh_.push_back(d);
    }
  }
  std::vector<Index>& cand = cand_;
  for (std::size_t k = 0; k < which.size(); ++k) {
    const Index d = which[k];
    cand.clear();
    candidates(p.pos[d], reach[k], cand);
    for (const Index j : cand) {
      if (j == d || has_pair(d, j)) continue;
      const auto e = static_cast<std::uint32_t>(pi.size());
      pi.push_back(d);
      pj.push_back(j);
      shear.push_back(Vec3::Zero());
      touching.push_back(0);
      local_inc_[d].push_back(e);
      local_inc_[j].push_back(e);
      local_keys_.insert((std::uint64_t(std::min(d, j)) << 32) | std::max(d, j));
    }
  }
}

void NeighborList::pairs_of(Index i, std::vector<std::uint32_t>& out) const {
  if (i < built_particles_)
    for (std::uint32_t q = inc_offset[i]; q < inc_offset[i + 1]; ++q) out.push_back(inc[q] >> 1);
  if (auto it = local_inc_.find(i); it != local_inc_.end()) out.insert(out.end(), it->second.begin(), it->second.end());
}

std::vector<std::pair<Id, Id>> brute_force_pairs(const Particles& p, double skin) {
  std::vector<std::pair<Id, Id>> out;
  const std::size_t n = p.size();
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      const double cut = p.radius[i] + p.radius[j] + skin;
      if ((p.pos[i] - p.pos[j]).squaredNorm() < cut * cut)
        out.emplace_back(std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j]));
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace frmdem
