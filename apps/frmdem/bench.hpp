#pragma once
#include <frmdem/run/registry.hpp>
#include <string>

namespace frmdem {
struct BenchOptions {
  std::string scene;
  long steps = 1000;
  double dt = 0;
  int threads = 1;
  double skin = 1e-4;
};
// Runs a shared/bench scene with the physics of its README; prints
// "<particles> particles, <steps> steps, <s> s, <x> particle-steps/s" last.
int run_bench(const BenchOptions& o, PluginRegistry& registry);
}  // namespace frmdem
