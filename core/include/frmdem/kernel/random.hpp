// Counter-based random numbers: a value depends only on (seed, key, counter),
// so results do not depend on thread count or on the order things happen in.
#pragma once
#include <cstdint>

namespace frmdem {

inline std::uint64_t mix64(std::uint64_t z) {
  // splitmix64 finaliser: a bijection with good avalanche.
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

class CounterRng {
 public:
  CounterRng(std::uint64_t seed, std::uint64_t key) : base_(mix64(seed ^ mix64(key + 0x632be59bd9b4e019ULL))) {}
  std::uint64_t next() { return mix64(base_ + 0x9e3779b97f4a7c15ULL * ++counter_); }
  // Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }

 private:
  std::uint64_t base_;
  std::uint64_t counter_ = 0;
};

}  // namespace frmdem
