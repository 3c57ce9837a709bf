// Physics steps per second of the PSM world with the tip pressing into the skin (compliant contact each step).
#include <benchmark/benchmark.h>

#include "kinematics/dvrk_models.hpp"
#include "sim/world.hpp"

namespace {

void BM_StepWithContact(benchmark::State& state) {
  const hfv::kinematics::ChainModel model(hfv::kinematics::PsmClassicLndParameters());
  hfv::frames::Pose X_WR = hfv::frames::Pose::Identity();
  X_WR.translation() = hfv::frames::Vec3(0.0, 0.0, 0.11);
  hfv::sim::WorldParameters p = hfv::sim::DefaultPsmWorldParameters(model, X_WR);
  p.q_initial[2] = 0.108;  // tip ~1.5 mm below the skin top: in contact from the first step
  hfv::sim::World world(model, p);
  const hfv::kinematics::JointVector q = p.q_initial;
  int k = 0;
  for (auto _ : state) {
    if (k++ % 33 == 0) world.SetJointTarget(q, 33);  // keep the watchdog fed, as the tick loop does
    world.Step();
  }
  benchmark::DoNotOptimize(world.LastStep().contact.normal_force_n);
  state.counters["normal_force_n"] = world.LastStep().contact.normal_force_n;
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_StepWithContact);

}  // namespace

BENCHMARK_MAIN();
