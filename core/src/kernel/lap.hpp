// Splits a stretch of wall-clock time into parts: each call books the time
// since the previous call (or construction) to one accumulator.
#pragma once
#include <chrono>

namespace frmdem::detail {

class Lap {
 public:
  Lap() : t_(Clock::now()) {}
  void operator()(double& into) {
    const Clock::time_point now = Clock::now();
    into += std::chrono::duration<double>(now - t_).count();
    t_ = now;
  }

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point t_;
};

}  // namespace frmdem::detail
