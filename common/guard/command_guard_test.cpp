// The command guard alone (no Bullet): validation, counting, clamping, the watchdog's latch-once hold.
#include "guard/command_guard.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace hfv::guard {
namespace {

using kinematics::JointVector;

CommandGuardParameters TwoJoints(LimitPolicy policy) {
  CommandGuardParameters p;
  p.lower = JointVector::Constant(2, -1.0);
  p.upper = JointVector::Constant(2, 1.0);
  p.watchdog_s = 0.1;
  p.limit_policy = policy;
  return p;
}

JointVector Q(double a, double b) {
  JointVector q(2);
  q << a, b;
  return q;
}

TEST(CommandGuard, RejectsBadParametersNamingTheField) {
  auto p = TwoJoints(LimitPolicy::kReject);
  p.watchdog_s = 0.0;
  try {
    CommandGuard g(p);
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("watchdog_s"), std::string::npos) << e.what();
  }
  p = TwoJoints(LimitPolicy::kReject);
  p.lower[1] = 2.0;
  EXPECT_THROW(CommandGuard{p}, std::invalid_argument);
  p = TwoJoints(LimitPolicy::kReject);
  p.upper.resize(3);
  EXPECT_THROW(CommandGuard{p}, std::invalid_argument);
}

TEST(CommandGuard, RejectsNonFiniteAndWrongSizeAndCountsThem) {
  CommandGuard g(TwoJoints(LimitPolicy::kClamp));
  JointVector out = Q(0.5, 0.5);
  EXPECT_EQ(g.Submit(Q(std::nan(""), 0.0), 0.01, out), CommandVerdict::kRejectedNonFinite);
  EXPECT_EQ(g.Submit(Q(0.0, std::numeric_limits<double>::infinity()), 0.02, out), CommandVerdict::kRejectedNonFinite);
  EXPECT_EQ(g.Submit(JointVector::Zero(3), 0.03, out), CommandVerdict::kRejectedWrongSize);
  EXPECT_EQ(out, Q(0.5, 0.5));  // untouched
  EXPECT_EQ(g.Status().rejected_non_finite_n, 2u);
  EXPECT_EQ(g.Status().rejected_wrong_size_n, 1u);
  EXPECT_EQ(g.Status().last_command_s, 0.0);  // rejected commands do not feed the watchdog
}

TEST(CommandGuard, OutOfLimitsRejectedOrClampedByPolicy) {
  JointVector out = Q(0.0, 0.0);
  CommandGuard reject(TwoJoints(LimitPolicy::kReject));
  EXPECT_EQ(reject.Submit(Q(1.5, 0.0), 0.0, out), CommandVerdict::kRejectedOutOfLimits);
  EXPECT_EQ(out, Q(0.0, 0.0));
  EXPECT_EQ(reject.Status().rejected_out_of_limits_n, 1u);
  EXPECT_EQ(reject.Submit(Q(1.0, -1.0), 0.0, out), CommandVerdict::kAccepted);  // on the limit is inside

  CommandGuard clamp(TwoJoints(LimitPolicy::kClamp));
  EXPECT_EQ(clamp.Submit(Q(1.5, -7.0), 0.0, out), CommandVerdict::kClamped);
  EXPECT_EQ(out, Q(1.0, -1.0));
  EXPECT_EQ(clamp.Status().clamped_n, 1u);
  EXPECT_EQ(clamp.Submit(Q(0.2, 0.3), 0.0, out), CommandVerdict::kAccepted);
  EXPECT_EQ(out, Q(0.2, 0.3));
  EXPECT_EQ(clamp.Status().accepted_n, 1u);
}

TEST(CommandGuard, WatchdogHoldsAtTheBoundLatchesOnceAndEndsOnANewCommand) {
  CommandGuard g(TwoJoints(LimitPolicy::kReject));
  JointVector out(2);
  ASSERT_EQ(g.Submit(Q(0.1, 0.2), 0.0, out), CommandVerdict::kAccepted);
  const double dt = 0.001;
  int began_at = -1;
  for (int k = 1; k <= 200; ++k) {
    const double t = k * dt;
    // The measured pose keeps changing (a sagging arm): the latch must not follow it.
    if (g.Update(t, Q(0.1 + 0.001 * k, 0.2))) {
      EXPECT_EQ(began_at, -1) << "a hold began twice";
      began_at = k;
    }
  }
  ASSERT_EQ(began_at, 100);  // 0.1 s after the command, on the 1 ms grid
  EXPECT_TRUE(g.Status().holding);
  EXPECT_DOUBLE_EQ(g.Status().hold_started_s, 0.1);
  EXPECT_DOUBLE_EQ(g.Status().hold_q[0], 0.1 + 0.001 * 100);
  EXPECT_EQ(g.Status().holds_n, 1u);
  // A rejected command does not end the hold.
  EXPECT_EQ(g.Submit(Q(std::nan(""), 0.0), 0.25, out), CommandVerdict::kRejectedNonFinite);
  EXPECT_TRUE(g.Status().holding);
  // A valid one does; the watchdog then counts again from it.
  EXPECT_EQ(g.Submit(Q(0.0, 0.0), 0.3, out), CommandVerdict::kAccepted);
  EXPECT_FALSE(g.Status().holding);
  EXPECT_FALSE(g.Update(0.399, Q(0.0, 0.0)));
  EXPECT_TRUE(g.Update(0.4, Q(0.0, 0.0)));
  EXPECT_EQ(g.Status().holds_n, 2u);
}

TEST(CommandGuard, HoldPoseIsClampedIntoLimitsAndFiniteValuesOnly) {
  CommandGuard g(TwoJoints(LimitPolicy::kReject));
  ASSERT_TRUE(g.Update(0.2, Q(3.0, -0.5)));
  EXPECT_EQ(g.Status().hold_q, Q(1.0, -0.5));
}

// The force guard's depth rule alone: f_pred = f + k (max(0, d + v h) - max(0, d)) against the guard level.
ForceGuardParameters Guard(double guard_n) {
  ForceGuardParameters p;
  p.guard_n = guard_n;
  p.horizon_s = 0.1;
  p.stiffness_n_per_m = 500.0;
  return p;
}

TEST(ForceGuard, RejectsBadParametersNamingTheField) {
  auto p = Guard(2.5);
  p.horizon_s = 0.0;
  try {
    ForceGuard g(p);
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("horizon_s"), std::string::npos) << e.what();
  }
  p = Guard(2.5);
  p.stiffness_n_per_m = -1.0;
  EXPECT_THROW(ForceGuard{p}, std::invalid_argument);
  p = Guard(std::nan(""));
  EXPECT_THROW(ForceGuard{p}, std::invalid_argument);
}

TEST(ForceGuard, PredictionAndAllowedDepth) {
  const ForceGuard g(Guard(2.5));
  // In contact: force + k v h.
  EXPECT_DOUBLE_EQ(g.PredictedForce(1.0, 0.002, 0.01), 1.0 + 500.0 * 0.01 * 0.1);
  // Out of contact: only what lies beyond the gap counts (3 mm above, 1 mm in after 0.1 s at 40 mm/s).
  EXPECT_NEAR(g.PredictedForce(0.0, -0.003, 0.04), 500.0 * 0.001, 1e-12);
  EXPECT_DOUBLE_EQ(g.PredictedForce(0.0, -0.003, 0.02), 0.0);
  // Moving away predicts no increase.
  EXPECT_DOUBLE_EQ(g.PredictedForce(1.0, 0.002, -0.05), 1.0);

  const double tick = 0.033;
  // In contact at 1 N (2 mm): 3 mm of budget to 2.5 N, of which one tick may take tick / h.
  EXPECT_NEAR(g.AllowedDepth(1.0, 0.002, 0.0, tick), 0.002 + (1.5 / 500.0) * tick / 0.1, 1e-15);
  // Far above the skin: the gap adds to the budget.
  EXPECT_NEAR(g.AllowedDepth(0.0, -0.01, 0.0, tick), -0.01 + (2.5 / 500.0 + 0.01) * tick / 0.1, 1e-15);
  // At or above the guard level: nothing deeper than now.
  EXPECT_DOUBLE_EQ(g.AllowedDepth(2.5, 0.005, 0.0, tick), 0.005);
  EXPECT_DOUBLE_EQ(g.AllowedDepth(2.8, 0.0056, 0.0, tick), 0.0056);
  // Below it but coming in fast enough to pass it within the horizon: nothing deeper than now.
  EXPECT_DOUBLE_EQ(g.AllowedDepth(2.0, 0.004, 0.011, tick), 0.004);
  // Horizon >= the command's length: the allowed end depth never passes the guard level's static depth.
  for (double f : {0.0, 0.5, 1.5, 2.4}) {
    const double d = f / 500.0;
    EXPECT_LE(f + 500.0 * (g.AllowedDepth(f, d, 0.0, tick) - d), 2.5 + 1e-12) << f;
    EXPECT_LE(f + 500.0 * (g.AllowedDepth(f, d, 0.0, 0.1) - d), 2.5 + 1e-12) << f;
  }
  // Not finite: no deeper than now. Off: anything.
  EXPECT_DOUBLE_EQ(g.AllowedDepth(std::nan(""), 0.001, 0.0, tick), 0.001);
  const ForceGuard off(Guard(0.0));
  EXPECT_FALSE(off.Enabled());
  EXPECT_TRUE(std::isinf(off.AllowedDepth(10.0, 0.02, 1.0, tick)));
}

TEST(ForceGuard, CountsCutsWithTheirTimes) {
  ForceGuard g(Guard(2.5));
  g.Count(false, 0.0, 0.1);
  g.Count(true, 0.002, 0.2);
  g.Count(true, 0.001, 0.3);
  EXPECT_EQ(g.Status().checked_n, 3u);
  EXPECT_EQ(g.Status().limited_n, 2u);
  EXPECT_DOUBLE_EQ(g.Status().first_limited_s, 0.2);
  EXPECT_DOUBLE_EQ(g.Status().last_limited_s, 0.3);
  EXPECT_DOUBLE_EQ(g.Status().max_excess_m, 0.002);
}

TEST(CommandGuard, StepCapRefusesALargerStepFromTheMeasuredJoints) {
  auto p = TwoJoints(LimitPolicy::kClamp);
  p.max_step = Q(0.1, 0.2);
  CommandGuard g(p);
  JointVector out = Q(0.0, 0.0);
  EXPECT_EQ(g.Submit(Q(0.15, 0.0), 0.01, Q(0.0, 0.0), out), CommandVerdict::kRejectedStepTooLarge);
  EXPECT_EQ(g.Submit(Q(0.0, -0.25), 0.02, Q(0.0, 0.0), out), CommandVerdict::kRejectedStepTooLarge);
  EXPECT_EQ(out, Q(0.0, 0.0));
  EXPECT_EQ(g.Status().last_command_s, 0.0);  // refused: the watchdog is not fed
  EXPECT_EQ(g.Submit(Q(0.15, -0.1), 0.03, Q(0.1, 0.0), out), CommandVerdict::kAccepted);  // from where the arm is
  EXPECT_EQ(out, Q(0.15, -0.1));
  // A clamped command is judged by what would be used: 1.5 clamps to 1.0, 0.05 from the arm.
  EXPECT_EQ(g.Submit(Q(1.5, 0.0), 0.04, Q(0.95, 0.0), out), CommandVerdict::kClamped);
  // No usable measured pose: the step cannot be judged, refused.
  EXPECT_EQ(g.Submit(Q(0.0, 0.0), 0.05, Q(std::nan(""), 0.0), out), CommandVerdict::kRejectedStepTooLarge);
  EXPECT_EQ(g.Status().rejected_step_n, 3u);
  p.max_step = Q(0.1, 0.0);
  EXPECT_THROW(CommandGuard{p}, std::invalid_argument);
  p.max_step = JointVector::Constant(3, 0.1);
  EXPECT_THROW(CommandGuard{p}, std::invalid_argument);
}

}  // namespace
}  // namespace hfv::guard
