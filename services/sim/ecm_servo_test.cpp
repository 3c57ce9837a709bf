// EcmServo (ecm_servo.hpp): exact velocity-capped steps, the interpolated setpoint landing on the target, the
// guard's rejections, the watchdog that never fires before the first command and holds once after the last,
// and the camera pose from forward kinematics (the caller's pose, bit for bit, while the joints are unmoved).
#include "sim/ecm_servo.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "kinematics/dvrk_models.hpp"

namespace {

using hfv::guard::CommandVerdict;
using hfv::kinematics::ChainModel;
using hfv::kinematics::JointVector;
using hfv::sim::EcmServo;
using hfv::sim::EcmServoParameters;

constexpr double kStep = 0.001;
constexpr int kSteps = 33;

JointVector Q(double yaw, double pitch, double ins, double roll) {
  JointVector q(4);
  q << yaw, pitch, ins, roll;
  return q;
}

struct Fixture {
  ChainModel model{hfv::kinematics::EcmClassicParameters()};
  EcmServoParameters p;
  hfv::frames::Pose X_WE = hfv::frames::Pose::Identity();
  Fixture() {
    X_WE.translation() = hfv::frames::Vec3(0.0, -0.05, 0.15);
    p.step_s = kStep;
    p.steps_per_tick = kSteps;
    p.watchdog_s = 0.1;
    p.command_step_cap_factor = 1.5;
    p.q_initial = Q(0.0, -0.32, 0.04, 0.0);
    p.X_WE = X_WE;
  }
  hfv::frames::Pose Fk(const JointVector& q) const {
    hfv::kinematics::ChainData d(model);
    EXPECT_EQ(hfv::kinematics::ForwardKinematics(model, q, d), hfv::kinematics::KinematicsStatus::kOk);
    return X_WE * d.X_BT;
  }
  EcmServo Make() const { return EcmServo(model, p, Fk(p.q_initial)); }
};

TEST(EcmServo, UncommandedItStaysExactlyAndNeverHolds) {
  Fixture f;
  hfv::frames::Pose X_WC0 = f.Fk(f.p.q_initial);
  X_WC0.translation().x() += 1e-12;  // a caller's pose within 1e-9 of FK is used as it is
  EcmServo ecm(f.model, f.p, X_WC0);
  ecm.Advance(10 * kSteps);  // far past the watchdog
  EXPECT_TRUE(ecm.Position() == f.p.q_initial);
  EXPECT_FALSE(ecm.GuardStatus().holding);
  EXPECT_EQ(ecm.GuardStatus().holds_n, 0u);
  EXPECT_TRUE(ecm.X_WC().matrix() == X_WC0.matrix());
  EXPECT_FALSE(ecm.Commanded());
}

TEST(EcmServo, MovesAtItsCapOneExactStepPerPhysicsStepAndLandsOnAReachableTarget) {
  Fixture f;
  EcmServo ecm = f.Make();
  // Yaw 1.4 x the cap's tick ahead: reachable only at the cap, 1 rad/s x 1 ms a step.
  const double tick_move = 1.0 * kStep * kSteps;
  JointVector q = f.p.q_initial;
  q[0] += 1.4 * tick_move;
  ASSERT_EQ(ecm.SetTarget(q, kSteps), CommandVerdict::kAccepted);
  double prev = ecm.Position()[0];
  for (int k = 0; k < kSteps; ++k) {
    ecm.Step();
    EXPECT_NEAR(ecm.Position()[0] - prev, 1.0 * kStep, 1e-15) << k;
    EXPECT_NEAR(ecm.Velocity()[0], 1.0, 1e-9);
    prev = ecm.Position()[0];
  }
  EXPECT_NEAR(ecm.Position()[0], tick_move, 1e-14);
  // The others were not commanded to move and did not.
  for (int i = 1; i < 4; ++i) EXPECT_EQ(ecm.Position()[i], f.p.q_initial[i]);
  // A target within one tick's reach is reached exactly at the tick's end (the setpoint lands on it).
  JointVector r = ecm.Position();
  r[2] += 0.002;  // 2 mm of insertion, under 0.2 m/s x 33 ms
  ASSERT_EQ(ecm.SetTarget(r, kSteps), CommandVerdict::kAccepted);
  ecm.Advance(kSteps);
  EXPECT_EQ(ecm.Position()[2], r[2]);
  EXPECT_EQ(ecm.Position()[0], r[0]);  // the yaw's target is now where it was measured
  // The camera pose is FK of the joints.
  const hfv::frames::Pose fk = f.Fk(ecm.Position());
  EXPECT_LT((ecm.X_WC().matrix() - fk.matrix()).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((ecm.X_WC().matrix() - (f.X_WE * ecm.X_EC()).matrix()).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(EcmServo, RejectsNonFiniteOutOfLimitsWrongSizeAndTooLargeSteps) {
  Fixture f;
  EcmServo ecm = f.Make();
  JointVector q = f.p.q_initial;
  q[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(ecm.SetTarget(q, kSteps), CommandVerdict::kRejectedNonFinite);
  q = f.p.q_initial;
  q[2] = 0.3;  // insertion upper limit 0.255 m
  EXPECT_EQ(ecm.SetTarget(q, kSteps), CommandVerdict::kRejectedOutOfLimits);
  q = f.p.q_initial;
  q[0] += 0.1;  // 0.1 rad > 1.5 x 1 rad/s x 33 ms
  EXPECT_EQ(ecm.SetTarget(q, kSteps), CommandVerdict::kRejectedStepTooLarge);
  EXPECT_EQ(ecm.SetTarget(JointVector::Zero(3), kSteps), CommandVerdict::kRejectedWrongSize);
  ecm.Advance(5 * kSteps);
  EXPECT_TRUE(ecm.Position() == f.p.q_initial);
  EXPECT_FALSE(ecm.Commanded());
  EXPECT_EQ(ecm.GuardStatus().rejected_non_finite_n, 1u);
  EXPECT_EQ(ecm.GuardStatus().rejected_out_of_limits_n, 1u);
  EXPECT_EQ(ecm.GuardStatus().rejected_step_n, 1u);
  EXPECT_EQ(ecm.GuardStatus().rejected_wrong_size_n, 1u);
  EXPECT_EQ(ecm.GuardStatus().accepted_n, 0u);
}

TEST(EcmServo, AfterTheLastCommandTheWatchdogHoldsOnceWhereItIs) {
  Fixture f;
  EcmServo ecm = f.Make();
  JointVector q = f.p.q_initial;
  q[0] += 0.04;  // more than a tick's reach: still moving when the commands stop
  ASSERT_EQ(ecm.SetTarget(q, 4 * kSteps), CommandVerdict::kAccepted);
  const double last_command_s = ecm.Time_s();
  while (!ecm.GuardStatus().holding && ecm.Time_s() < 1.0) ecm.Step();
  ASSERT_TRUE(ecm.GuardStatus().holding);
  EXPECT_NEAR(ecm.GuardStatus().hold_started_s, last_command_s + 0.1, 1.5 * kStep);
  const JointVector held = ecm.Position();
  EXPECT_LT(held[0], q[0]);  // the hold came before the target was reached
  ecm.Advance(10 * kSteps);
  EXPECT_TRUE(ecm.Position() == held);
  EXPECT_EQ(ecm.GuardStatus().holds_n, 1u);
  // A new command ends the hold.
  JointVector r = held;
  r[3] += 0.01;
  ASSERT_EQ(ecm.SetTarget(r, kSteps), CommandVerdict::kAccepted);
  EXPECT_FALSE(ecm.GuardStatus().holding);
  ecm.Advance(kSteps);
  EXPECT_EQ(ecm.Position()[3], r[3]);
}

TEST(EcmServo, HoldNowStopsAMove) {
  Fixture f;
  EcmServo ecm = f.Make();
  JointVector q = f.p.q_initial;
  q[0] += 0.03;
  ASSERT_EQ(ecm.SetTarget(q, kSteps), CommandVerdict::kAccepted);
  ecm.Advance(10);
  ecm.HoldNow();
  ecm.Step();
  const JointVector held = ecm.Position();
  ecm.Advance(kSteps);
  EXPECT_TRUE(ecm.Position() == held);
  EXPECT_TRUE(ecm.GuardStatus().holding);
}

}  // namespace
