#include "ik/ik.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <stdexcept>
#include <string>

#include "kinematics/dvrk_models.hpp"
#include "kinematics/sampling.hpp"
#include "testing/alloc_count.hpp"

namespace hfv::ik {
namespace {

using frames::Pose;
using frames::Vec3;
using kinematics::ChainData;
using kinematics::ChainModel;
using kinematics::JointType;
using kinematics::JointVector;

JointVector RandomWithinLimits(const ChainModel& model, std::mt19937& rng, double min_insertion_m) {
  return kinematics::SampleWithinLimits(model, rng, min_insertion_m);
}

// One tick of motion at the velocity caps with random signs, clamped into the limits.
JointVector OneTickAway(const ChainModel& model, const JointVector& q, std::mt19937& rng, double ticks = 1.0) {
  JointVector seed = q;
  std::bernoulli_distribution coin(0.5);
  for (int i = 0; i < model.NumJoints(); ++i) {
    const double step = model.VelocityLimits()[i] * kinematics::kDefaultTick_s * ticks;
    seed[i] += coin(rng) ? step : -step;
  }
  kinematics::ClampToLimits(model, seed);
  return seed;
}

class PsmIk : public ::testing::Test {
 protected:
  Pose Fk(const JointVector& q) {
    kinematics::ForwardKinematics(model, q, data);
    return data.X_BT;
  }
  // Residuals recomputed from FK, independent of the solver's own report.
  void Residuals(const JointVector& q, const Pose& target, double& pos_m, double& rot_rad) {
    const frames::Vec6 e = frames::PoseErrorInBase(Fk(q), target);
    pos_m = e.head<3>().norm();
    rot_rad = e.tail<3>().norm();
  }

  ChainModel model{kinematics::PsmClassicLndParameters()};
  ChainData data{model};
  IkWorkspace ws{model};
  IkOptions options;
};

// The bar: >= 99.5 % of 1000 random reachable targets, each from a seed one tick away at the caps,
// converge to 1e-6 m and 1e-5 rad within the iteration cap; no solution outside the limits.
TEST_F(PsmIk, RandomReachableTargetsFromOneTickAway) {
  std::mt19937 rng(2024);
  constexpr int kTargets = 1000;
  int converged = 0, limited = 0, damped = 0, max_iterations = 0;
  long total_iterations = 0;
  double total_us = 0.0, worst_us = 0.0;
  for (int k = 0; k < kTargets; ++k) {
    const JointVector q_target = RandomWithinLimits(model, rng, 0.03);
    const Pose X_RT_target = Fk(q_target);
    const JointVector q_seed = OneTickAway(model, q_target, rng);
    JointVector q_out(6);
    const auto t0 = std::chrono::steady_clock::now();
    const IkStatus status = Solve(model, options, X_RT_target, q_seed, ws, q_out);
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    total_us += us;
    worst_us = std::max(worst_us, us);
    ASSERT_TRUE(kinematics::WithinLimits(model, q_out)) << "q_out = " << q_out.transpose();
    double pos_m, rot_rad;
    Residuals(q_out, X_RT_target, pos_m, rot_rad);
    EXPECT_NEAR(pos_m, status.residual_position_m, 1e-12);
    EXPECT_NEAR(rot_rad, status.residual_rotation_rad, 1e-12);
    if (status.converged) {
      EXPECT_EQ(status.reason, IkReason::kConverged);
      EXPECT_LE(pos_m, 1e-6);
      EXPECT_LE(rot_rad, 1e-5);
      EXPECT_LE(status.iterations, options.max_iterations);
    }
    if (status.converged && pos_m <= 1e-6 && rot_rad <= 1e-5) {
      ++converged;
    } else {
      std::printf("[ info ] not converged: %s, |e| = %.3g m, %.3g rad, q_target = %.4f %.4f %.4f %.4f %.4f %.4f\n",
                  ToString(status.reason), pos_m, rot_rad, q_target[0], q_target[1], q_target[2], q_target[3],
                  q_target[4], q_target[5]);
    }
    total_iterations += status.iterations;
    max_iterations = std::max(max_iterations, status.iterations);
    limited += status.limited ? 1 : 0;
    damped += status.damped ? 1 : 0;
  }
  const double rate = static_cast<double>(converged) / kTargets;
  std::printf(
      "[ info ] IK: %d / %d converged (%.1f %%), iterations mean %.2f max %d, limited %d, damped %d, "
      "solve time mean %.1f us max %.1f us (not asserted)\n",
      converged, kTargets, 100.0 * rate, static_cast<double>(total_iterations) / kTargets, max_iterations, limited,
      damped, total_us / kTargets, worst_us);
  EXPECT_GE(rate, 0.995);
}

// Targets with joints exactly on their limits (probability 0.3 per non-insertion joint): the active set
// holds those joints on the limit and the solve still converges, inside the limits.
TEST_F(PsmIk, TargetsOnJointLimitsConverge) {
  std::mt19937 rng(77);
  std::bernoulli_distribution on_limit(0.3), upper(0.5);
  int converged = 0;
  for (int k = 0; k < 300; ++k) {
    JointVector q_target = RandomWithinLimits(model, rng, 0.03);
    for (int i = 0; i < 6; ++i) {
      if (i != 2 && on_limit(rng)) q_target[i] = upper(rng) ? model.UpperLimits()[i] : model.LowerLimits()[i];
    }
    const Pose target = Fk(q_target);
    JointVector q_out(6);
    const IkStatus status = Solve(model, options, target, OneTickAway(model, q_target, rng), ws, q_out);
    ASSERT_TRUE(kinematics::WithinLimits(model, q_out));
    converged += status.converged ? 1 : 0;
  }
  EXPECT_GE(converged, 297);
}

// 1 m beyond the tip: insertion saturates, the solve reports a clear non-converged status within limits.
TEST_F(PsmIk, UnreachableTargetGivesClearStatus) {
  const JointVector q_seed = (JointVector(6) << 0.2, -0.1, 0.12, 0.3, 0.2, -0.1).finished();
  Pose target = Fk(q_seed);
  target.translation() += Vec3(0.3, -0.4, -0.866).normalized() * 1.0;
  JointVector q_out(6);
  const IkStatus status = Solve(model, options, target, q_seed, ws, q_out);
  EXPECT_FALSE(status.converged);
  EXPECT_EQ(status.reason, IkReason::kUnreachable) << ToString(status.reason);
  EXPECT_TRUE(status.limited);
  EXPECT_TRUE(status.joint_limit_active);
  EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
  EXPECT_DOUBLE_EQ(q_out[2], model.UpperLimits()[2]);  // fully inserted towards the target
  EXPECT_GT(status.residual_position_m, 0.7);
  EXPECT_LE(status.iterations, options.max_iterations);
  std::printf("[ info ] unreachable: %s after %d iterations, residual %.3f m\n", ToString(status.reason),
              status.iterations, status.residual_position_m);
}

// A target that needs the wrist pitch beyond its limit: the joint stays on its limit, status says limited.
TEST_F(PsmIk, JointLimitHeldAndReported) {
  JointVector q_beyond = (JointVector(6) << 0.1, 0.2, 0.1, 0.4, 1.55, 0.3).finished();  // q5 > 1.396
  const Pose target = Fk(q_beyond);
  JointVector q_seed = q_beyond;
  q_seed[4] = 1.30;
  JointVector q_out(6);
  const IkStatus status = Solve(model, options, target, q_seed, ws, q_out);
  EXPECT_FALSE(status.converged);
  EXPECT_TRUE(status.limited);
  EXPECT_TRUE(status.joint_limit_active);
  EXPECT_FALSE(status.displacement_capped);
  EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
  EXPECT_DOUBLE_EQ(q_out[4], model.UpperLimits()[4]);

  // On the limit but reachable: converges with the joint exactly there.
  q_beyond[4] = model.UpperLimits()[4];
  const IkStatus at_limit = Solve(model, options, Fk(q_beyond), q_seed, ws, q_out);
  EXPECT_TRUE(at_limit.converged) << ToString(at_limit.reason);
  EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
}

// A seed given outside the limits is clamped first and the solve still converges inside them.
TEST_F(PsmIk, SeedOutsideLimitsIsClamped) {
  const JointVector q_target = (JointVector(6) << 0.0, 0.0, 0.02 + 0.22, 0.0, 0.0, 0.0).finished();
  JointVector q_seed = q_target;
  q_seed[2] = 0.26;  // beyond the 0.240 m insertion limit
  JointVector q_out(6);
  const IkStatus status = Solve(model, options, Fk(q_target), q_seed, ws, q_out);
  EXPECT_TRUE(status.converged) << ToString(status.reason);
  EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
}

// The per-solve displacement cap (velocity cap x tick): a target two ticks away is approached by one tick.
TEST_F(PsmIk, DisplacementCapLimitsOneSolve) {
  std::mt19937 rng(7);
  IkOptions capped = options;
  capped.displacement_cap_tick_s = kinematics::kDefaultTick_s;
  int capped_count = 0;
  for (int k = 0; k < 50; ++k) {
    const JointVector q_target = RandomWithinLimits(model, rng, 0.05);
    const Pose target = Fk(q_target);
    const JointVector q_seed = OneTickAway(model, q_target, rng, 2.0);
    JointVector q_out(6);
    const IkStatus status = Solve(model, capped, target, q_seed, ws, q_out);
    ASSERT_TRUE(kinematics::WithinLimits(model, q_out));
    for (int i = 0; i < 6; ++i) {
      ASSERT_LE(std::abs(q_out[i] - q_seed[i]), model.VelocityLimits()[i] * capped.displacement_cap_tick_s + 1e-12);
    }
    if (!status.converged) {
      EXPECT_TRUE(status.limited);
      EXPECT_TRUE(status.displacement_capped);
      EXPECT_EQ(status.reason, IkReason::kUnreachable);
      ++capped_count;
    }
    // Closer than the initial guess was.
    double pos_seed, rot_seed, pos_out, rot_out;
    Residuals(q_seed, target, pos_seed, rot_seed);
    Residuals(q_out, target, pos_out, rot_out);
    EXPECT_LT(std::hypot(pos_out, 0.05 * rot_out), std::hypot(pos_seed, 0.05 * rot_seed));
  }
  EXPECT_GT(capped_count, 40);  // most targets two ticks away need more than one tick of motion
  // Without the cap, the same kind of target converges.
  const JointVector q_target = (JointVector(6) << 0.3, 0.2, 0.1, -0.5, 0.4, 0.2).finished();
  JointVector q_out(6);
  EXPECT_TRUE(Solve(model, options, Fk(q_target), OneTickAway(model, q_target, rng, 2.0), ws, q_out).converged);
}

// At the wrist-through-RCM singularity (q3 = 0.0156 m) the damping engages and the result stays finite.
TEST_F(PsmIk, SingularityIsDampedAndFinite) {
  const JointVector q_target = (JointVector(6) << 0.2, -0.1, 0.0156, 0.3, 0.2, -0.1).finished();
  JointVector q_seed = q_target;
  q_seed[0] += 0.1;
  q_seed[2] += 0.01;
  JointVector q_out(6);
  const IkStatus status = Solve(model, options, Fk(q_target), q_seed, ws, q_out);
  EXPECT_TRUE(status.damped);
  EXPECT_TRUE(q_out.allFinite());
  EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
  EXPECT_LT(status.residual_position_m, 1e-4);
  std::printf("[ info ] at the singularity: %s, %d iterations, residual %.2g m %.2g rad\n", ToString(status.reason),
              status.iterations, status.residual_position_m, status.residual_rotation_rad);
}

TEST_F(PsmIk, InvalidInputs) {
  const JointVector q_seed = (JointVector(6) << 0.2, -0.1, 0.12, 0.3, 0.2, -0.1).finished();
  JointVector q_out = JointVector::Constant(6, 7.0);

  Pose nan_target = Fk(q_seed);
  nan_target.translation().x() = std::nan("");
  IkStatus status = Solve(model, options, nan_target, q_seed, ws, q_out);
  EXPECT_EQ(status.reason, IkReason::kInvalidInput);
  EXPECT_FALSE(status.converged);
  EXPECT_TRUE(q_out.isApprox(q_seed, 0.0));  // safe output: the (clamped) seed

  q_out.setConstant(7.0);
  JointVector nan_seed = q_seed;
  nan_seed[3] = std::nan("");
  status = Solve(model, options, Fk(q_seed), nan_seed, ws, q_out);
  EXPECT_EQ(status.reason, IkReason::kInvalidInput);
  EXPECT_TRUE((q_out.array() == 7.0).all());  // unusable seed: q_out untouched

  JointVector short_seed = q_seed.head(5);
  EXPECT_EQ(Solve(model, options, Fk(q_seed), short_seed, ws, q_out).reason, IkReason::kInvalidInput);

  IkOptions bad = options;
  bad.gain = 0.0;
  EXPECT_EQ(Solve(model, bad, Fk(q_seed), q_seed, ws, q_out).reason, IkReason::kInvalidInput);
  EXPECT_STREQ(bad.FirstInvalidField(), "gain");
  try {
    bad.Validate();
    ADD_FAILURE() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), "IkOptions: gain is 0, expected in (0, 1]");
  }
  bad = options;
  bad.tolerance_position_m = -1.0;
  EXPECT_THROW(bad.Validate(), std::invalid_argument);
  EXPECT_NO_THROW(options.Validate());

  const ChainModel ecm(kinematics::EcmClassicParameters());
  IkWorkspace ecm_ws(ecm);
  EXPECT_EQ(Solve(model, options, Fk(q_seed), q_seed, ecm_ws, q_out).reason, IkReason::kInvalidInput);

  JointVector alpha = JointVector::Constant(6, 0.1);
  alpha[5] = std::nan("");
  EXPECT_EQ(StepOnce(model, options, Fk(q_seed), q_seed, alpha, ws, q_out).reason, IkReason::kInvalidInput);
  EXPECT_EQ(StepOnce(model, options, nan_target, q_seed, JointVector::Constant(6, 0.1), ws, q_out).reason,
            IkReason::kInvalidInput);
}

// The parity profile's one scaled step per tick (alpha = 0.063 [1 1 1 1.2 0.2 0], q6 frozen) moves toward the
// target every tick; with alpha = 1 a single step is a full Newton step.
TEST_F(PsmIk, StepOnceMovesTowardTarget) {
  const JointVector alpha = (JointVector(6) << 0.063, 0.063, 0.063, 0.063 * 1.2, 0.063 * 0.2, 0.0).finished();
  std::mt19937 rng(5);
  for (int k = 0; k < 100; ++k) {
    const JointVector q_target = RandomWithinLimits(model, rng, 0.05);
    JointVector q = OneTickAway(model, q_target, rng);
    q[5] = q_target[5];  // the parity profile never moves q6
    const Pose target = Fk(q_target);
    double pos0, rot0;
    Residuals(q, target, pos0, rot0);
    JointVector q_next(6);
    double previous = std::hypot(pos0, 0.05 * rot0);
    for (int tick = 0; tick < 20; ++tick) {
      const IkStatus status = StepOnce(model, options, target, q, alpha, ws, q_next);
      ASSERT_NE(status.reason, IkReason::kInvalidInput);
      EXPECT_EQ(status.iterations, 1);
      EXPECT_EQ(q_next[5], q[5]);
      EXPECT_TRUE(kinematics::WithinLimits(model, q_next));
      const double now = std::hypot(status.residual_position_m, 0.05 * status.residual_rotation_rad);
      EXPECT_LT(now, previous) << "tick " << tick;
      previous = now;
      q = q_next;
    }
  }
  // Full step: one Newton step from one tick away cuts the error by far more than the 6.3 % of a parity step.
  const JointVector q_target = (JointVector(6) << 0.3, 0.2, 0.1, -0.5, 0.4, 0.2).finished();
  const JointVector q_seed = OneTickAway(model, q_target, rng);
  double pos0, rot0;
  Residuals(q_seed, Fk(q_target), pos0, rot0);
  JointVector q_next(6);
  const IkStatus full = StepOnce(model, options, Fk(q_target), q_seed, JointVector::Constant(6, 1.0), ws, q_next);
  EXPECT_LT(full.residual_position_m, 0.2 * pos0);
  EXPECT_LT(full.residual_rotation_rad, 0.2 * rot0);
}

// Real-time safety: after construction, FK, Jacobian, Solve and StepOnce allocate nothing.
TEST_F(PsmIk, HotPathDoesNotAllocate) {
  std::mt19937 rng(9);
  const JointVector q_target = RandomWithinLimits(model, rng, 0.03);
  const Pose target = Fk(q_target);
  const JointVector q_seed = OneTickAway(model, q_target, rng);
  const JointVector alpha = JointVector::Constant(6, 0.063);
  Pose far = target;
  far.translation().z() -= 1.0;
  JointVector q_out(6);
  IkOptions capped = options;
  capped.displacement_cap_tick_s = kinematics::kDefaultTick_s;
  // Positive control: the counter sees a heap allocation.
  void* (*volatile allocate)(std::size_t) = std::malloc;
  hfv::testing::StartCountingAllocations();
  std::free(allocate(64));
  ASSERT_EQ(hfv::testing::StopCountingAllocations(), 1);

  hfv::testing::StartCountingAllocations();
  kinematics::ComputeJacobian(model, q_seed, data);
  const IkStatus a = Solve(model, options, target, q_seed, ws, q_out);
  const IkStatus b = Solve(model, capped, far, q_seed, ws, q_out);
  const IkStatus c = StepOnce(model, options, target, q_seed, alpha, ws, q_out);
  EXPECT_EQ(hfv::testing::StopCountingAllocations(), 0);
  EXPECT_TRUE(a.converged);
  EXPECT_FALSE(b.converged);
  EXPECT_EQ(c.iterations, 1);
}

// Of `count` targets made by the chain's own FK at random configurations, how many Solve reaches from a seed one
// tick of motion away (default options); every solution must be within the limits.
int ConvergedFromOneTickAway(const ChainModel& model, unsigned seed, int count) {
  ChainData data(model);
  IkWorkspace ws(model);
  IkOptions options;
  std::mt19937 rng(seed);
  int converged = 0;
  for (int k = 0; k < count; ++k) {
    const JointVector q_target = RandomWithinLimits(model, rng, 0.03);
    kinematics::ForwardKinematics(model, q_target, data);
    const JointVector q_seed = OneTickAway(model, q_target, rng);
    JointVector q_out(model.NumJoints());
    const IkStatus status = Solve(model, options, data.X_BT, q_seed, ws, q_out);
    EXPECT_TRUE(kinematics::WithinLimits(model, q_out));
    converged += status.converged ? 1 : 0;
  }
  return converged;
}

// A 4-joint chain (the ECM, camera as tool): a 6-D target made by its own FK is reached by least squares.
TEST(OtherChains, EcmReachesItsOwnPoses) {
  const ChainModel ecm(kinematics::EcmClassicParameters());
  EXPECT_GE(ConvergedFromOneTickAway(ecm, 31, 200), 199);
}

// A redundant 7-joint chain (the PSM with an extra roll at the tip) exercises the wide (J J^T) branch.
TEST(OtherChains, RedundantChainConverges) {
  kinematics::ChainParameters p = kinematics::PsmClassicLndParameters();
  kinematics::DhJoint extra;
  extra.name = "extra_roll";
  extra.alpha_rad = M_PI / 2;
  extra.a_m = 0.005;
  extra.d_m = 0.003;
  extra.lower = -2.0;
  extra.upper = 2.0;
  extra.velocity_max = 5.0;
  p.name = "psm_plus_one";
  p.joints.push_back(extra);
  const ChainModel model(p);
  EXPECT_GE(ConvergedFromOneTickAway(model, 41, 200), 198);
}

}  // namespace
}  // namespace hfv::ik
