// A typed event bus. The loop publishes; criteria, boundaries, measurements
// and writers subscribe. Events are per step or rarer, never per contact.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <tuple>
#include <vector>

namespace frmdem {

class Simulation;

struct StageBegin { const Simulation& sim; std::size_t index; const std::string& name; };
struct StageEnd { const Simulation& sim; std::size_t index; const std::string& name; const std::string& reason; };
struct StepBegin { const Simulation& sim; };
struct ForcesComputed { const Simulation& sim; };
struct Breakage { const Simulation& sim; std::size_t events; };
// `what`: "timeseries", "vtk" or "voids" (more kinds come with the measurement issues).
struct OutputDue { const Simulation& sim; const std::string& what; };
struct RunEnd { const Simulation& sim; const std::string& reason; };

class EventBus {
 public:
  template <class E>
  void subscribe(std::function<void(const E&)> fn) {
    std::get<std::vector<std::function<void(const E&)>>>(slots_).push_back(std::move(fn));
  }
  template <class E>
  void publish(const E& e) const {
    for (const auto& fn : std::get<std::vector<std::function<void(const E&)>>>(slots_)) fn(e);
  }
  // True if anyone listens: the loop skips building events nobody wants.
  template <class E>
  bool wanted() const {
    return !std::get<std::vector<std::function<void(const E&)>>>(slots_).empty();
  }

 private:
  template <class... E>
  using Slots = std::tuple<std::vector<std::function<void(const E&)>>...>;
  Slots<StageBegin, StageEnd, StepBegin, ForcesComputed, Breakage, OutputDue, RunEnd> slots_;
};

}  // namespace frmdem
