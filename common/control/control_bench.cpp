// Per-tick costs of the control chain (label bench, numbers only, not asserted; docs/METHOD.md §Bar targets: an IK
// solve <= 50 us): PSM forward kinematics + Jacobian, one IK solve to convergence from a seed one tick away, the 8x6
// interaction matrix + its damped pseudo-inverse, and one step of the hybrid law (default parameters).
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "camera/pinhole.hpp"
#include "camera/pseudo_inverse.hpp"
#include "control/hybrid_law.hpp"
#include "ik/ik.hpp"
#include "kinematics/dh_chain.hpp"
#include "kinematics/dvrk_models.hpp"
#include "kinematics/sampling.hpp"

namespace {

using hfv::frames::Pose;
using hfv::frames::Vec3;
using hfv::kinematics::ChainData;
using hfv::kinematics::ChainModel;
using hfv::kinematics::JointVector;

const ChainModel& Psm() {
  static const ChainModel model(hfv::kinematics::PsmClassicLndParameters());
  return model;
}

// A fixed set of configurations within the limits (insertion >= 0.03 m), cycled through by the benchmarks.
std::vector<JointVector> Samples(int n) {
  std::mt19937 rng(8);
  std::vector<JointVector> out;
  for (int i = 0; i < n; ++i) out.push_back(hfv::kinematics::SampleWithinLimits(Psm(), rng, 0.03));
  return out;
}

void BM_FkJacobian(benchmark::State& state) {
  ChainData data(Psm());
  const std::vector<JointVector> qs = Samples(64);
  size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(hfv::kinematics::ComputeJacobian(Psm(), qs[k++ % qs.size()], data));
    benchmark::DoNotOptimize(data.J_T.data());
  }
}
BENCHMARK(BM_FkJacobian)->Unit(benchmark::kMicrosecond);

// Each target is FK(q), the initial guess q moved by one tick at the velocity caps (what hfv-ik solves every tick).
void BM_IkSolve(benchmark::State& state) {
  const ChainModel& model = Psm();
  ChainData data(model);
  hfv::ik::IkWorkspace ws(model);
  const hfv::ik::IkOptions options;
  std::mt19937 rng(9);
  std::bernoulli_distribution coin(0.5);
  std::vector<Pose> targets;
  std::vector<JointVector> seeds;
  for (const JointVector& q : Samples(64)) {
    hfv::kinematics::ForwardKinematics(model, q, data);
    targets.push_back(data.X_BT);
    JointVector seed = q;
    for (int i = 0; i < model.NumJoints(); ++i) {
      const double step = model.VelocityLimits()[i] * hfv::kinematics::kDefaultTick_s;
      seed[i] += coin(rng) ? step : -step;
    }
    hfv::kinematics::ClampToLimits(model, seed);
    seeds.push_back(seed);
  }
  JointVector q_out(model.NumJoints());
  size_t k = 0, converged = 0, iterations = 0;
  for (auto _ : state) {
    const size_t i = k++ % targets.size();
    const hfv::ik::IkStatus st = hfv::ik::Solve(model, options, targets[i], seeds[i], ws, q_out);
    converged += st.converged ? 1 : 0;
    iterations += static_cast<size_t>(st.iterations);
  }
  state.counters["converged"] = static_cast<double>(converged) / static_cast<double>(k);
  state.counters["iterations"] = static_cast<double>(iterations) / static_cast<double>(k);
}
BENCHMARK(BM_IkSolve)->Unit(benchmark::kMicrosecond);

// Four landmarks 6 mm above the tip (tool frame), seen by a camera 0.126 m away looking along +z of R.
struct ServoScene {
  Pose X_RT = Pose::Identity();
  Pose X_RC = Pose::Identity();
  hfv::camera::Features s = hfv::camera::Features::Zero();
  hfv::camera::Depths Z = hfv::camera::Depths::Ones();
  hfv::camera::Features s_d = hfv::camera::Features::Zero();
  hfv::camera::Depths Z_d = hfv::camera::Depths::Ones();
};

ServoScene MakeServoScene(const hfv::camera::PinholeCamera& cam) {
  ServoScene sc;
  ChainData data(Psm());
  JointVector q = JointVector::Zero(6);
  q[2] = 0.12;
  hfv::kinematics::ForwardKinematics(Psm(), q, data);
  sc.X_RT = data.X_BT;
  sc.X_RC.translation() = Vec3(0.001, -0.002, -0.25);
  const Vec3 p_T[4] = {Vec3(0.006, 0.004, -0.006), Vec3(-0.005, 0.005, -0.006), Vec3(-0.004, -0.006, -0.006),
                       Vec3(0.007, -0.003, -0.006)};
  Vec3 p_C[4];
  for (int i = 0; i < 4; ++i) p_C[i] = sc.X_RC.inverse() * (sc.X_RT * p_T[i]);
  cam.ProjectFeatures(p_C, &sc.s, &sc.Z);
  sc.s_d = sc.s;
  for (int i = 0; i < 8; ++i) sc.s_d[i] += (i % 2 == 0 ? 3.0 : -2.0);
  sc.Z_d = sc.Z;
  return sc;
}

void BM_InteractionPseudoInverse(benchmark::State& state) {
  const hfv::camera::PinholeCamera cam(hfv::camera::DefaultIntrinsics());
  const ServoScene sc = MakeServoScene(cam);
  hfv::camera::Mat86 L;
  hfv::camera::Mat68 L_pinv;
  for (auto _ : state) {
    cam.Interaction(hfv::camera::DepthChoice::kMean, sc.s, sc.Z, sc.s_d, sc.Z_d, &L);
    benchmark::DoNotOptimize(hfv::camera::PseudoInverse(L, 0.0, &L_pinv));
    benchmark::DoNotOptimize(L_pinv.data());
  }
}
BENCHMARK(BM_InteractionPseudoInverse)->Unit(benchmark::kMicrosecond);

void BM_HybridLawStep(benchmark::State& state) {
  const hfv::camera::Intrinsics k = hfv::camera::DefaultIntrinsics();
  const hfv::control::HybridLaw law(hfv::control::DefaultHybridParams(), k);
  const ServoScene sc = MakeServoScene(hfv::camera::PinholeCamera(k));
  hfv::control::HybridInput in;
  in.s_px = sc.s;
  in.Z_m = sc.Z;
  in.s_d_px = sc.s_d;
  in.Z_d_m = sc.Z_d;
  in.X_RT = sc.X_RT;
  in.X_RC = sc.X_RC;
  in.f_S[2] = 0.45;
  in.use_axis_target = true;
  in.axis_target_R = Vec3(0.0, 0.0, -1.0);
  hfv::control::HybridState st;
  st.Reset();
  hfv::control::HybridOutput out;
  size_t ok = 0, n = 0;
  for (auto _ : state) {
    ok += law.Step(in, &st, &out) == hfv::control::LawStatus::kOk ? 1 : 0;
    ++n;
    benchmark::DoNotOptimize(out.X_RT_next.data());
  }
  state.counters["ok"] = static_cast<double>(ok) / static_cast<double>(n);
}
BENCHMARK(BM_HybridLawStep)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
