// Physics steps per second of the PSM world with the tip pressing into the skin (compliant contact each step), on
// the flat skin and on the curved ones (the closest surface point is found every step: a cylinder in closed form,
// bumps by Newton).
#include <benchmark/benchmark.h>

#include "kinematics/dvrk_models.hpp"
#include "sim/world.hpp"

namespace {

void StepWithContact(benchmark::State& state, const hfv::surface::SurfaceParameters& surface) {
  const hfv::kinematics::ChainModel model(hfv::kinematics::PsmClassicLndParameters());
  hfv::frames::Pose X_WR = hfv::frames::Pose::Identity();
  X_WR.translation() = hfv::frames::Vec3(0.0, 0.0, 0.11);
  hfv::sim::WorldParameters p = hfv::sim::DefaultPsmWorldParameters(model, X_WR);
  p.q_initial[2] = 0.108;  // tip ~1.5 mm below the skin top: in contact from the first step
  p.skin.surface = hfv::surface::Surface(surface);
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
void BM_StepWithContact(benchmark::State& state) { StepWithContact(state, hfv::surface::SurfaceParameters{}); }
BENCHMARK(BM_StepWithContact);

// The crest of a 60 mm cylinder and the top of a 4 mm bump stay at z = 0 under the tip: the same contact.
void BM_StepWithContactOnCylinder(benchmark::State& state) {
  hfv::surface::SurfaceParameters s;
  s.shape = hfv::surface::Shape::kCylinder;
  s.radius_m = 0.06;
  StepWithContact(state, s);
}
BENCHMARK(BM_StepWithContactOnCylinder);

void BM_StepWithContactOnBumps(benchmark::State& state) {
  hfv::surface::SurfaceParameters s;
  s.shape = hfv::surface::Shape::kHeightField;
  s.ref_z_m = -0.004;
  s.num_bumps = 3;
  s.bumps[0] = {0.0, 0.0, 0.004, 0.015};
  s.bumps[1] = {0.02, 0.0, -0.003, 0.016};
  s.bumps[2] = {-0.02, 0.005, 0.005, 0.018};
  StepWithContact(state, s);
}
BENCHMARK(BM_StepWithContactOnBumps);

}  // namespace

BENCHMARK_MAIN();
