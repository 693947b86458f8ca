// The event bus: subscribers get every event of their type, in order, and the
// kernel can tell when nobody listens.
#include <frmdem/simulation.hpp>

#include <gtest/gtest.h>

using namespace frmdem;

TEST(EventBus, SubscribersSeeEveryStepAndForcePassOfARun) {
  Simulation sim;
  ParticleInit p;
  p.radius = 1e-3;
  p.density = 2790;
  sim.add_particle(p);
  EXPECT_FALSE(sim.bus.wanted<StepBegin>());
  std::vector<std::uint64_t> steps;
  int forces = 0;
  double last_time = -1;
  sim.bus.subscribe<StepBegin>([&](const StepBegin& e) { steps.push_back(e.sim.step_count()); });
  sim.bus.subscribe<ForcesComputed>([&](const ForcesComputed& e) {
    ++forces;
    last_time = e.sim.time();
  });
  EXPECT_TRUE(sim.bus.wanted<StepBegin>());
  EXPECT_FALSE(sim.bus.wanted<RunEnd>());
  sim.init();  // the first force pass
  for (int s = 0; s < 10; ++s) sim.step();
  ASSERT_EQ(steps.size(), 10u);
  for (std::size_t k = 0; k < steps.size(); ++k) EXPECT_EQ(steps[k], k);  // published before the step advances
  EXPECT_EQ(forces, 11);
  EXPECT_DOUBLE_EQ(last_time, sim.time());
}

TEST(EventBus, SeveralSubscribersOfOneTypeAreCalledInSubscriptionOrder) {
  EventBus bus;
  std::string order;
  bus.subscribe<RunEnd>([&](const RunEnd& e) { order += "a:" + e.reason + ";"; });
  bus.subscribe<RunEnd>([&](const RunEnd& e) { order += "b:" + e.reason + ";"; });
  Simulation sim;
  const std::string why = "done";
  bus.publish(RunEnd{sim, why});
  EXPECT_EQ(order, "a:done;b:done;");
}
