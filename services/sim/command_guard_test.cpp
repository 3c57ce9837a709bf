// The command guard alone (no Bullet): validation, counting, clamping, the watchdog's latch-once hold.
#include "sim/command_guard.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace hfv::sim {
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

}  // namespace
}  // namespace hfv::sim
