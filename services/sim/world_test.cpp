// The Bullet world: frames against the kinematics library, servo dynamics, the skin's spring, determinism,
// the watchdog hold, and the command guard in front of the motors.
#include "sim/world.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "kinematics/dvrk_models.hpp"
#include "kinematics/sampling.hpp"
#include "surface/surface.hpp"

namespace hfv::sim {
namespace {

using frames::Pose;
using frames::Vec3;
using kinematics::ChainModel;
using kinematics::JointVector;

constexpr int kYaw = 0;
constexpr int kInsertion = 2;

const ChainModel& Psm() {
  static const ChainModel model(kinematics::PsmClassicLndParameters());
  return model;
}

// RCM 0.11 m above the skin, axes of the world: at q = (0, 0, q3, 0, 0, 0) the tool points straight down and
// the tip is at z = 0.11 - q3 - 0.0037 m (docs/METHOD.md §Facts: -0.1237 m at q3 = 0.12).
Pose RcmAboveSkin() {
  Pose X = Pose::Identity();
  X.translation() = Vec3(0.0, 0.0, 0.11);
  return X;
}

JointVector Home(double q3) {
  JointVector q = JointVector::Zero(6);
  q[kInsertion] = q3;
  return q;
}

TEST(SimWorld, RejectsBadParametersNamingTheField) {
  WorldParameters p = DefaultPsmWorldParameters(Psm());
  p.links[3].mass_kg = -1.0;
  try {
    World w(Psm(), p);
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("links[3].mass_kg"), std::string::npos) << e.what();
  }
  p = DefaultPsmWorldParameters(Psm());
  p.skin.stiffness_n_per_m = 0.0;
  EXPECT_THROW(World(Psm(), p), std::invalid_argument);
  p = DefaultPsmWorldParameters(Psm());
  p.q_initial[kInsertion] = 0.5;
  EXPECT_THROW(World(Psm(), p), std::invalid_argument);
}

// The jaw is kinematic: toward its (clamped) target at its velocity cap, per step and once per tick.
TEST(SimWorld, JawMovesAtItsVelocityCapPerStepAndPerTick) {
  WorldParameters p = DefaultPsmWorldParameters(Psm());
  p.jaw.lower_rad = -0.3;
  p.jaw.upper_rad = 1.2;
  p.jaw.q_initial_rad = 0.1;
  p.jaw.velocity_limit_rad_per_s = 2.0;
  World world(Psm(), p);
  EXPECT_EQ(world.Jaw_rad(), 0.1);
  world.SetJawTarget(5.0);  // clamped to 1.2
  world.Step();
  EXPECT_DOUBLE_EQ(world.Jaw_rad(), 0.1 + 2.0 * p.step_s);
  world.TickWithoutCommand();  // one move of the cap over the tick
  EXPECT_DOUBLE_EQ(world.Jaw_rad(), 0.1 + 2.0 * p.step_s + 2.0 * (p.step_s * p.steps_per_tick));
  for (int i = 0; i < 20; ++i) world.Tick(world.LastStep().joints.position);
  EXPECT_EQ(world.Jaw_rad(), 1.2);  // at the clamped target, no overshoot
  world.SetJawTarget(std::nan(""));  // ignored
  world.TickWithoutCommand();
  EXPECT_EQ(world.Jaw_rad(), 1.2);
  world.SetJawTarget(-1.0);  // clamped to -0.3
  for (int i = 0; i < 30; ++i) world.TickWithoutCommand();
  EXPECT_EQ(world.Jaw_rad(), -0.3);
  p.jaw.q_initial_rad = 1.5;  // outside the limits
  EXPECT_THROW(World(Psm(), p), std::invalid_argument);
  p.jaw.q_initial_rad = 0.0;
  p.jaw.velocity_limit_rad_per_s = 0.0;
  EXPECT_THROW(World(Psm(), p), std::invalid_argument);
}

// (1) Bullet's link frames are the DH chain's: X_WL_i == X_WR * FK_i at 200 random configurations.
TEST(SimWorld, BulletLinkFramesEqualChainKinematics) {
  Pose X_WR = frames::FromPositionRpy(Vec3(0.05, -0.02, 0.13), Vec3(0.3, -0.5, 1.2));
  World world(Psm(), DefaultPsmWorldParameters(Psm(), X_WR));
  kinematics::ChainData data(Psm());
  std::mt19937 rng(20240603);
  double max_pos_err = 0.0, max_rot_err = 0.0;
  for (int sample = 0; sample < 200; ++sample) {
    const JointVector q = kinematics::SampleWithinLimits(Psm(), rng, 0.03);
    ASSERT_TRUE(world.ResetJointState(q));
    if (sample % 2 == 1) world.Step();  // also after a physics step (the arm barely moves in 1 ms)
    const JointVector q_now = world.LastStep().joints.position;
    ASSERT_EQ(kinematics::ForwardKinematics(Psm(), q_now, data), kinematics::KinematicsStatus::kOk);
    for (int i = 0; i <= 6; ++i) {
      const Pose expected = X_WR * (i < 6 ? data.X_BL[static_cast<size_t>(i)] : data.X_BT);
      const Pose actual = i < 6 ? world.BulletLinkFrame_W(i) : world.BulletToolFrame_W();
      const double pe = (expected.translation() - actual.translation()).norm();
      const double re = frames::LogSO3(expected.linear().transpose() * actual.linear()).norm();
      max_pos_err = std::max(max_pos_err, pe);
      max_rot_err = std::max(max_rot_err, re);
      ASSERT_LT(pe, 1e-6) << "sample " << sample << " frame " << i;
      ASSERT_LT(re, 1e-6) << "sample " << sample << " frame " << i;
    }
    const Pose X_RT = X_WR.inverse(Eigen::Isometry) * world.BulletToolFrame_W();
    ASSERT_LT((world.LastStep().X_RT.translation() - X_RT.translation()).norm(), 1e-9);
  }
  std::printf("[frames] 200 configurations: max position error %.3g m, max rotation error %.3g rad\n", max_pos_err,
              max_rot_err);
  // docs/METHOD.md §Facts's check, through Bullet.
  World w2(Psm(), DefaultPsmWorldParameters(Psm()));
  ASSERT_TRUE(w2.ResetJointState(Home(0.12)));
  EXPECT_LT((w2.LastStep().X_RT.translation() - Vec3(0.0, 0.0, -0.1237)).norm(), 1e-4);
}

struct StepResponse {
  double peak_speed = 0.0;
  double settle_s = std::numeric_limits<double>::quiet_NaN();  // first time within tol of the target
  double half_s = std::numeric_limits<double>::quiet_NaN();    // first time past half the distance
  double overshoot = 0.0;
  double max_effort_ratio = 0.0;  // max over joints and steps of |effort| / limit
};

StepResponse RunStep(World& world, int joint, double distance, double tol, int steps) {
  const auto& p = world.Parameters();
  JointVector target = world.LastStep().joints.position;
  const double q0 = target[joint];
  target[joint] += distance;
  EXPECT_EQ(world.SetJointTarget(target, 1), CommandVerdict::kAccepted);
  StepResponse r;
  const double t0 = world.Time_s();
  for (int k = 0; k < steps; ++k) {
    if (k > 0 && k % 33 == 0) world.SetJointTarget(target, 33);  // keep the watchdog fed
    world.Step();
    const auto& s = world.LastStep();
    r.peak_speed = std::max(r.peak_speed, std::abs(s.joints.velocity[joint]));
    for (int i = 0; i < 6; ++i) {
      r.max_effort_ratio =
          std::max(r.max_effort_ratio, std::abs(s.joints.effort[i]) / p.servos[static_cast<size_t>(i)].effort_limit);
    }
    const double moved = (s.joints.position[joint] - q0) / distance;
    if (std::isnan(r.half_s) && moved >= 0.5) r.half_s = s.time_s - t0;
    if (std::isnan(r.settle_s) && std::abs(s.joints.position[joint] - target[joint]) <= tol) r.settle_s = s.time_s - t0;
    r.overshoot = std::max(r.overshoot, (moved - 1.0) * std::abs(distance));
  }
  return r;
}

// (2) The servo has real dynamics: velocity caps, a lag, force limits.
TEST(SimWorld, ServoStepResponseShowsVelocityCapLagAndForceLimits) {
  struct Case {
    int joint;
    double distance;
    double tol;
  };
  for (const Case c : {Case{kYaw, 0.5, 1e-3}, Case{kInsertion, 0.05, 1e-4}, Case{3, 1.0, 1e-3}}) {
    World world(Psm(), DefaultPsmWorldParameters(Psm()));
    const double cap = Psm().VelocityLimits()[c.joint];
    const StepResponse r = RunStep(world, c.joint, c.distance, c.tol, 600);
    const double accel = world.Parameters().servos[static_cast<size_t>(c.joint)].accel_limit;
    const double ideal_s = c.distance / cap;  // at the cap all the way
    const double trapezoid_s = ideal_s + cap / accel;  // accelerating and braking at the servo's limit
    std::printf("[servo] joint %d step %.3g: peak |qdot| %.6g (cap %.3g), half-way at %.1f ms, within %.0e after %.1f ms "
                "(distance/cap = %.1f ms, trapezoid %.1f ms), overshoot %.3g, max effort/limit %.4f\n",
                c.joint, c.distance, r.peak_speed, cap, 1e3 * r.half_s, c.tol, 1e3 * r.settle_s, 1e3 * ideal_s, 1e3 * trapezoid_s,
                r.overshoot, r.max_effort_ratio);
    EXPECT_LE(r.peak_speed, cap * (1.0 + 1e-3));
    EXPECT_GE(r.peak_speed, cap * 0.99);  // the move is long enough to reach the cap
    ASSERT_FALSE(std::isnan(r.settle_s));
    EXPECT_GE(r.settle_s, ideal_s);          // never faster than the cap allows
    EXPECT_LE(r.settle_s, trapezoid_s + 0.03);
    EXPECT_LT(r.overshoot, c.tol);
    EXPECT_GT(r.half_s, 0.5 * ideal_s);      // lag: half the distance takes longer than at full speed
    EXPECT_LE(r.max_effort_ratio, 1.0 + 1e-9);
  }

  // Lag of a small move interpolated over one tick (below the cap): the joint trails the setpoint.
  {
    World world(Psm(), DefaultPsmWorldParameters(Psm()));
    JointVector target = world.LastStep().joints.position;
    target[kYaw] += 0.02;
    world.SetJointTarget(target, 33);
    double max_lag = 0.0;
    int settle_steps = -1;
    for (int k = 1; k <= 100; ++k) {
      world.Step();
      const auto& s = world.LastStep();
      max_lag = std::max(max_lag, s.setpoint[kYaw] - s.joints.position[kYaw]);
      if (settle_steps < 0 && std::abs(s.joints.position[kYaw] - target[kYaw]) < 1e-5) settle_steps = k;
    }
    std::printf("[servo] 0.02 rad yaw over one tick: max lag behind the setpoint %.3g rad, within 1e-5 rad after %d ms\n",
                max_lag, settle_steps);
    EXPECT_GT(max_lag, 1e-4);
    EXPECT_GT(settle_steps, 33);
    EXPECT_LT(settle_steps, 100);
  }

  // Overload: push the tip back along the shaft with 30 N while the insertion (limit 20 N) is told to go
  // 20 mm deeper: the motor saturates at its limit and gives way; the joint never reaches its target.
  {
    World world(Psm(), DefaultPsmWorldParameters(Psm()));
    const Vec3 z_shaft_W = world.BulletLinkFrame_W(kInsertion).linear().col(2);
    world.SetExternalTipForce(-30.0 * z_shaft_W);
    JointVector target = world.LastStep().joints.position;
    const double q0 = target[kInsertion];
    target[kInsertion] += 0.02;
    double max_effort = 0.0, max_q = q0;
    for (int tick = 0; tick < 10; ++tick) {
      world.SetJointTarget(target, 33);
      for (int k = 0; k < 33; ++k) {
        world.Step();
        max_effort = std::max(max_effort, std::abs(world.LastStep().joints.effort[kInsertion]));
        max_q = std::max(max_q, world.LastStep().joints.position[kInsertion]);
      }
    }
    const double limit = world.Parameters().servos[kInsertion].effort_limit;
    std::printf("[servo] overloaded insertion: max effort %.6g N (limit %.3g N), max q %.5g m, target %.5g m, end q %.5g m\n",
                max_effort, limit, max_q, target[kInsertion], world.LastStep().joints.position[kInsertion]);
    EXPECT_LE(max_effort, limit * (1.0 + 1e-9));
    EXPECT_GT(max_effort, 0.99 * limit);
    EXPECT_LT(max_q, target[kInsertion] - 0.01);
    EXPECT_LT(world.LastStep().joints.position[kInsertion], q0);  // pushed back
  }
}

// (3) The skin's spring: a constant force F pressing the tip (insertion made force-free, so only the
// external force and the skin act along the shaft; the other joints hold) settles at pen = F / k and the
// raw wrench f_z = F.
TEST(SimWorld, ConstantPressGivesPenetrationFOverKAndWrenchF) {
  double worst_pen = 0.0, worst_fz = 0.0;
  for (double k : {200.0, 500.0, 2000.0}) {
    for (double F : {0.1, 0.5, 1.0, 2.0, 3.0}) {
      WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
      p.skin.stiffness_n_per_m = k;
      // Start from rest with the tip 0.1 mm above the skin: a long drop would bounce on the unilateral
      // spring (the damping only acts in contact) and take long to settle.
      p.q_initial = Home(0.1062);
      World world(Psm(), p);
      ASSERT_TRUE(world.SetMotorEffortLimit(kInsertion, 0.0));
      world.SetExternalTipForce(Vec3(0.0, 0.0, -F));
      double fmax = 0.0;
      for (int tick = 0; tick < 100; ++tick) {  // 3.3 s, with the watchdog fed with the home pose
        const TickRecord& t = world.Tick(Home(0.1062));
        fmax = std::max(fmax, t.normal_force_max_n);
      }
      const StepRecord& s = world.LastStep();
      const double pen_err = std::abs(s.contact.penetration_m - F / k) / (F / k);
      const double fz_err = std::abs(s.wrench_S[2] - F) / F;
      const double fn_err = std::abs(s.contact.normal_force_n - F) / F;
      worst_pen = std::max(worst_pen, pen_err);
      worst_fz = std::max(worst_fz, fz_err);
      std::printf("[skin] k %6.0f N/m  F %.1f N: pen %.4f mm (F/k %.4f mm, err %.2e), f_z %.5f N (err %.2e), "
                  "f_n err %.2e, |f_xy| %.1e N, peak f_n %.3f N\n",
                  k, F, 1e3 * s.contact.penetration_m, 1e3 * F / k, pen_err, s.wrench_S[2], fz_err, fn_err,
                  s.wrench_S.head<2>().norm(), fmax);
      EXPECT_LT(pen_err, 0.05);
      EXPECT_LT(fz_err, 0.05);
      EXPECT_LT(fn_err, 0.05);
      EXPECT_NEAR(s.X_WT.linear().col(2).z(), -1.0, 1e-6);  // the tool is perpendicular to the skin
    }
  }
  std::printf("[skin] worst relative errors: penetration %.2e, f_z %.2e\n", worst_pen, worst_fz);
}

// A command sequence that makes contact, slides on the skin and leaves it again.
JointVector Trajectory(int tick) {
  const double t = tick * 0.033;
  JointVector q = Home(0.1);
  q[kInsertion] = 0.1 + 0.009 * (1.0 - std::cos(1.5 * t));  // down to ~11 mm below the first contact
  q[kYaw] = 0.1 * std::sin(0.8 * t);
  q[1] = 0.05 * std::sin(0.5 * t);
  q[3] = 0.3 * std::sin(t);
  q[4] = 0.2 * std::sin(1.3 * t);
  q[5] = -0.2 * std::sin(0.7 * t);
  return q;
}

// (4) Two worlds fed the same commands give bit-identical trajectories and wrenches.
TEST(SimWorld, LockstepIsBitIdentical) {
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.q_initial = Home(0.1);
  World a(Psm(), p);
  World b(Psm(), p);
  double fmax = 0.0;
  for (int tick = 0; tick < 150; ++tick) {
    const JointVector q = Trajectory(tick);
    const TickRecord& ta = a.Tick(q);
    const TickRecord& tb = b.Tick(q);
    fmax = std::max(fmax, ta.normal_force_max_n);
    ASSERT_EQ(0, std::memcmp(ta.joints.position.data(), tb.joints.position.data(), 6 * sizeof(double))) << tick;
    ASSERT_EQ(0, std::memcmp(ta.joints.velocity.data(), tb.joints.velocity.data(), 6 * sizeof(double))) << tick;
    ASSERT_EQ(0, std::memcmp(ta.joints.effort.data(), tb.joints.effort.data(), 6 * sizeof(double))) << tick;
    ASSERT_EQ(0, std::memcmp(ta.wrench_S.data(), tb.wrench_S.data(), ta.wrench_S.size() * sizeof(Wrench))) << tick;
    ASSERT_EQ(0, std::memcmp(ta.normal_force_n.data(), tb.normal_force_n.data(), ta.normal_force_n.size() * sizeof(double)));
    ASSERT_EQ(0, std::memcmp(ta.X_WT.data(), tb.X_WT.data(), 16 * sizeof(double))) << tick;
  }
  std::printf("[determinism] 150 ticks (4950 steps) bit-identical; peak normal force %.3f N\n", fmax);
  EXPECT_GT(fmax, 1.0);  // the sequence did press into the skin
}

// (5) Watchdog: commands stop -> hold at the bound, the arm stops within 30 ms and stays put (in contact).
TEST(SimWorld, WatchdogHoldsAtTheBoundAndTheArmStaysPut) {
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.q_initial = Home(0.1);
  World world(Psm(), p);
  // Move in (to ~1 N on the 500 N/m skin) and sideways, one command per tick; the last command is sent at
  // the start of tick 39 while the arm is moving.
  double t_last_cmd = 0.0;
  for (int tick = 0; tick < 40; ++tick) {
    JointVector q = Home(0.1 + std::min(1.0, tick / 20.0) * 0.0083);
    q[kYaw] = 0.02 * tick * 0.033 * 10.0 / 10.0;  // 0.6 rad/s ramp
    q[3] = 0.5 * tick * 0.033;                    // 0.5 rad/s roll ramp
    t_last_cmd = world.Time_s();
    ASSERT_EQ(world.Tick(q).verdict, CommandVerdict::kAccepted);
  }
  ASSERT_FALSE(world.GuardStatus().holding);
  double hold_t = std::numeric_limits<double>::quiet_NaN();
  double quiet_t = std::numeric_limits<double>::quiet_NaN();
  JointVector q_hold;
  double drift = 0.0;
  for (int k = 0; k < 1300; ++k) {
    world.Step();
    const StepRecord& s = world.LastStep();
    if (std::isnan(hold_t) && s.holding) hold_t = world.GuardStatus().hold_started_s;
    if (!std::isnan(hold_t) && std::isnan(quiet_t) && s.joints.velocity.cwiseAbs().maxCoeff() < 1e-3) {
      quiet_t = s.time_s;
      q_hold = s.joints.position;
    }
    if (!std::isnan(quiet_t) && s.time_s <= quiet_t + 1.0) {
      drift = std::max(drift, (s.joints.position - q_hold).cwiseAbs().maxCoeff());
    }
  }
  ASSERT_FALSE(std::isnan(hold_t));
  ASSERT_FALSE(std::isnan(quiet_t));
  const double dt = p.step_s;
  std::printf("[watchdog] last command at %.3f s, hold began at %.3f s (bound %.3f s), |qdot| < 1e-3 %.1f ms after, "
              "drift over 1 s %.3g, force in hold %.3f N, holds %llu\n",
              t_last_cmd, hold_t, t_last_cmd + p.watchdog_s, 1e3 * (quiet_t - hold_t), drift,
              world.LastStep().contact.normal_force_n,
              static_cast<unsigned long long>(world.GuardStatus().holds_n));
  EXPECT_GE(hold_t, t_last_cmd + p.watchdog_s - 1e-9);
  EXPECT_LE(hold_t, t_last_cmd + p.watchdog_s + dt + 1e-9);
  EXPECT_LE(quiet_t - hold_t, 0.030);
  EXPECT_LT(drift, 1e-5);
  EXPECT_EQ(world.GuardStatus().holds_n, 1u);
  EXPECT_GT(world.LastStep().contact.normal_force_n, 0.5);  // still pressing: no sag, no lift
  // The hold pose is the one latched when the hold began.
  for (int i = 0; i < 6; ++i) EXPECT_EQ(world.LastStep().setpoint[i], world.GuardStatus().hold_q[i]);
  // A new valid command ends the hold.
  world.Tick(world.LastStep().joints.position);
  EXPECT_FALSE(world.GuardStatus().holding);

  // For information: the hold latched in the middle of a fast move (no assertion on how fast it stops).
  World fast(Psm(), DefaultPsmWorldParameters(Psm()));
  JointVector far = fast.LastStep().joints.position;
  far[kYaw] = 1.2;
  fast.Tick(far);
  double hold2 = std::numeric_limits<double>::quiet_NaN(), quiet2 = hold2, speed_at_hold = 0.0;
  for (int k = 0; k < 400; ++k) {
    fast.Step();
    const StepRecord& s = fast.LastStep();
    if (std::isnan(hold2) && s.holding) {
      hold2 = s.time_s;
      speed_at_hold = s.joints.velocity.cwiseAbs().maxCoeff();
    }
    if (!std::isnan(hold2) && std::isnan(quiet2) && s.joints.velocity.cwiseAbs().maxCoeff() < 1e-3) quiet2 = s.time_s;
  }
  std::printf("[watchdog] hold during a 5 rad/s move: speed at hold %.3g rad/s, still after %.1f ms\n", speed_at_hold,
              1e3 * (quiet2 - hold2));
}

// (6) Non-finite and out-of-limit commands never reach the motors.
TEST(SimWorld, BadCommandsNeverReachTheMotors) {
  for (LimitPolicy policy : {LimitPolicy::kReject, LimitPolicy::kClamp}) {
    WorldParameters p = DefaultPsmWorldParameters(Psm());
    p.limit_policy = policy;
    p.watchdog_s = 100.0;  // no hold in this test: it would (rightly) move the setpoint to the latched pose
    World world(Psm(), p);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    JointVector good = Home(0.12);
    good[kYaw] = 0.3;
    world.Tick(good);
    const JointVector setpoint_before = world.LastStep().setpoint;
    std::vector<JointVector> bad;
    for (int i = 0; i < 6; ++i) {
      JointVector q = good;
      q[i] = nan;
      bad.push_back(q);
      q[i] = -inf;
      bad.push_back(q);
    }
    std::vector<JointVector> outside;
    for (int i = 0; i < 6; ++i) {
      JointVector q = good;
      q[i] = Psm().UpperLimits()[i] + 0.5;
      outside.push_back(q);
      q[i] = Psm().LowerLimits()[i] - 0.5;
      outside.push_back(q);
    }
    auto check_motors = [&](const char* what) {
      const StepRecord& s = world.LastStep();
      for (int i = 0; i < 6; ++i) {
        ASSERT_TRUE(std::isfinite(s.setpoint[i])) << what;
        ASSERT_TRUE(std::isfinite(s.velocity_target[i])) << what;
        ASSERT_GE(s.setpoint[i], Psm().LowerLimits()[i]) << what;
        ASSERT_LE(s.setpoint[i], Psm().UpperLimits()[i]) << what;
        ASSERT_LE(std::abs(s.velocity_target[i]), Psm().VelocityLimits()[i]) << what;
        ASSERT_TRUE(std::isfinite(s.joints.position[i])) << what;
        ASSERT_GE(s.joints.position[i], Psm().LowerLimits()[i] - 1e-3) << what;
        ASSERT_LE(s.joints.position[i], Psm().UpperLimits()[i] + 1e-3) << what;
      }
    };
    for (const JointVector& q : bad) {
      EXPECT_EQ(world.SetJointTarget(q, 33), CommandVerdict::kRejectedNonFinite);
      for (int k = 0; k < 33; ++k) {
        world.Step();
        check_motors("non-finite");
      }
    }
    EXPECT_EQ(world.LastStep().setpoint, setpoint_before);  // the rejected commands changed nothing
    EXPECT_EQ(world.SetJointTarget(JointVector::Zero(5), 33), CommandVerdict::kRejectedWrongSize);
    for (const JointVector& q : outside) {
      const TickRecord& t = world.Tick(q);
      EXPECT_EQ(t.verdict, policy == LimitPolicy::kReject ? CommandVerdict::kRejectedOutOfLimits : CommandVerdict::kClamped);
      check_motors("out of limits");
      for (int k = 0; k < 60; ++k) {  // let a clamped move arrive at the limit
        world.Step();
        check_motors("out of limits, after");
      }
    }
    const CommandGuardStatus& g = world.GuardStatus();
    std::printf("[guard] policy %s: accepted %llu, clamped %llu, rejected non-finite %llu, wrong size %llu, out of "
                "limits %llu\n",
                policy == LimitPolicy::kReject ? "reject" : "clamp", static_cast<unsigned long long>(g.accepted_n),
                static_cast<unsigned long long>(g.clamped_n), static_cast<unsigned long long>(g.rejected_non_finite_n),
                static_cast<unsigned long long>(g.rejected_wrong_size_n),
                static_cast<unsigned long long>(g.rejected_out_of_limits_n));
    EXPECT_EQ(g.rejected_non_finite_n, 12u);
    EXPECT_EQ(g.rejected_wrong_size_n, 1u);
    EXPECT_EQ(g.rejected_out_of_limits_n, policy == LimitPolicy::kReject ? 12u : 0u);
    EXPECT_EQ(g.clamped_n, policy == LimitPolicy::kClamp ? 12u : 0u);
  }
}

// (7) The force guard in the command path (docs/FAULTS.md): a command stream that drives the tool straight into the
// skin to twice f_max (3 N) is cut back so that the true force (every 1 kHz step) never passes the guard level plus
// kGuardMarginN, over skin stiffness 200-2000 N/m and approach speeds 2-200 mm/s; retreat commands are accepted
// untouched and take the force back to zero; the same stream without the guard does pass f_max (so the stream
// is a real test of the guard).
constexpr double kGuardN = 2.5;
constexpr double kFMaxN = 3.0;
/// The stated margin over the guard level. The guard slows the approach geometrically (each tick may close
/// tick / horizon of the depth left before the level), so the skin's damping force (c v) and the servo's lag
/// behind its setpoint are both small when the level is reached; measured worst 0.0002 N.
constexpr double kGuardMarginN = 0.05;

struct PressResult {
  double peak_n = 0.0;            // the largest true normal force of any step
  double peak_pressing_end_n = 0.0;  // the force at the end of the pushing phase
  double end_n = 0.0;             // after the retreat
  uint64_t limited = 0;           // commands cut back
  int retreat_limited = 0;        // retreat commands that were cut back (must be 0)
  int retreat_rejected = 0;       // retreat commands not usable (must be 0)
  double yaw_err_pressing = 0.0;  // |yaw - commanded yaw| at the end of the pushing phase
};

PressResult Press(double k, double speed_m_s, bool guard_on) {
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.skin.stiffness_n_per_m = k;
  p.q_initial = Home(0.1);  // tip 6.3 mm above the skin; contact from q3 = 0.1063 m
  p.force_guard_n = guard_on ? kGuardN : 0.0;
  p.force_guard_horizon_s = 0.1;
  World world(Psm(), p);
  const double contact_q3 = 0.1063;
  const double deepest_q3 = contact_q3 + 2.0 * kFMaxN / k;  // would press with 2 f_max
  const double tick_s = 0.033;
  PressResult r;
  double q3 = 0.1, yaw = 0.0;
  // Push: ramp in at speed_m_s to the deepest point, keep commanding it (and a slow yaw swing) for 1.5 s more.
  const int push_ticks = static_cast<int>(std::ceil((deepest_q3 - 0.1) / (speed_m_s * tick_s))) + 45;
  for (int tick = 0; tick < push_ticks; ++tick) {
    q3 = std::min(deepest_q3, q3 + speed_m_s * tick_s);
    yaw = 0.02 * std::sin(0.5 * tick * tick_s);
    JointVector q = Home(q3);
    q[kYaw] = yaw;
    const TickRecord& t = world.Tick(q);
    r.peak_n = std::max(r.peak_n, t.normal_force_max_n);
  }
  r.peak_pressing_end_n = world.LastStep().contact.normal_force_n;
  r.yaw_err_pressing = std::abs(world.LastStep().joints.position[kYaw] - yaw);
  r.limited = world.ForceGuardState().limited_n;
  // Retreat at 5 mm/s from where the tool is to 5 mm above the first contact.
  q3 = world.LastStep().joints.position[kInsertion];
  while (q3 > contact_q3 - 0.005) {
    q3 -= 0.005 * tick_s;
    JointVector q = Home(q3);
    q[kYaw] = yaw;
    const TickRecord& t = world.Tick(q);
    if (t.verdict == CommandVerdict::kForceLimited) r.retreat_limited++;
    if (!IsUsable(t.verdict)) r.retreat_rejected++;
    r.peak_n = std::max(r.peak_n, t.normal_force_max_n);
  }
  for (int tick = 0; tick < 10; ++tick) world.Tick(Home(q3));
  r.end_n = world.LastStep().contact.normal_force_n;
  return r;
}

TEST(SimWorld, ForceGuardKeepsTheTrueForceBelowTheGuardLevelAndLetsRetreatsThrough) {
  double worst = 0.0;
  for (double k : {200.0, 500.0, 2000.0}) {
    for (double speed : {0.002, 0.01, 0.05, 0.2}) {
      const PressResult on = Press(k, speed, true);
      std::printf("[force guard] k %6.0f N/m, approach %4.1f mm/s, pushed to 2 f_max: peak true force %.4f N (guard "
                  "%.2f N + margin %.2f N), at the end of the push %.4f N, %llu commands cut back, yaw error while "
                  "cut %.1e rad; retreat: %d cut, %d rejected, force after it %.3f N\n",
                  k, 1e3 * speed, on.peak_n, kGuardN, kGuardMarginN, on.peak_pressing_end_n,
                  static_cast<unsigned long long>(on.limited), on.yaw_err_pressing, on.retreat_limited,
                  on.retreat_rejected, on.end_n);
      worst = std::max(worst, on.peak_n - kGuardN);
      EXPECT_LE(on.peak_n, kGuardN + kGuardMarginN) << "k " << k << " speed " << speed;
      EXPECT_GT(on.peak_pressing_end_n, 0.9 * kGuardN) << "the guard held the tool short of its level";
      EXPECT_GT(on.limited, 0u);
      EXPECT_LT(on.yaw_err_pressing, 2e-3) << "the motion along the skin was lost with the cut";
      EXPECT_EQ(on.retreat_limited, 0);
      EXPECT_EQ(on.retreat_rejected, 0);
      EXPECT_EQ(on.end_n, 0.0);
    }
  }
  // Without the guard the same stream passes f_max.
  const PressResult off = Press(500.0, 0.01, false);
  std::printf("[force guard] worst peak above the guard level %.4f N; without the guard (k 500, 10 mm/s): peak %.3f "
              "N, %llu cut\n",
              worst, off.peak_n, static_cast<unsigned long long>(off.limited));
  EXPECT_GT(off.peak_n, kFMaxN);
  EXPECT_EQ(off.limited, 0u);
}

// The guard must not touch an ordinary contact: pressing to f_d = 0.5 N at 2 mm/s and holding there.
TEST(SimWorld, ForceGuardLeavesAnOrdinaryContactAlone) {
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.q_initial = Home(0.1);
  p.force_guard_n = kGuardN;
  World world(Psm(), p);
  double q3 = 0.1, peak = 0.0;
  for (int tick = 0; tick < 200; ++tick) {
    q3 = std::min(0.1063 + 0.5 / 500.0, q3 + 0.002 * 0.033);
    const TickRecord& t = world.Tick(Home(q3));
    ASSERT_EQ(t.verdict, CommandVerdict::kAccepted) << tick;
    peak = std::max(peak, t.normal_force_max_n);
  }
  EXPECT_EQ(world.ForceGuardState().limited_n, 0u);
  EXPECT_EQ(world.ForceGuardState().checked_n, 200u);
  EXPECT_NEAR(world.LastStep().contact.normal_force_n, 0.5, 0.05);
  std::printf("[force guard] ordinary contact to 0.5 N at 2 mm/s: 0 of 200 commands cut, peak %.3f N\n", peak);
}


// (8) The force guard over the whole interpolated move (docs/FAULTS.md): two streams whose every command ENDS at a
// depth an end-point check lets through, but whose path does not.
constexpr double kPathGuardN = 1.0;

Vec3 TipOf(const JointVector& q) {
  kinematics::ChainData data(Psm());
  kinematics::ForwardKinematics(Psm(), q, data);
  return RcmAboveSkin() * data.X_BT.translation();
}

struct SweepResult {
  double peak_n = 0.0;
  uint64_t limited = 0;
  int accepted_uncut = 0;  // commands accepted as they were
};

// Side entry: the tip starts beside the skin's footprint, 4 mm below the top of its surface, and a yaw sweep
// carries it sideways into the skin (the footprint's edge 2 mm away). Before the tip is over the skin nothing
// touches it, so the force jumps at the edge to k x the depth it enters at, unless the guard judges the path by
// the depth it enters at. Over the three surface shapes (the cylinder's axis and the sweep both along the
// tip's direction of motion; the height field with a bump in the footprint).
SweepResult SideEntry(surface::Shape shape, bool guard_on) {
  const double k = 1000.0;
  const double q3 = 0.1103;  // tip 4 mm below z = 0
  JointVector q0 = Home(q3);
  JointVector q1 = q0;
  q1[kYaw] = 0.01;
  const Vec3 tip0 = TipOf(q0);
  Vec3 dir = TipOf(q1) - tip0;
  dir.z() = 0.0;
  dir.normalize();
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.skin.stiffness_n_per_m = k;
  p.skin.size_x_m = 0.02;
  p.skin.size_y_m = 0.02;
  const Vec3 centre = tip0 + dir * 0.012;  // the footprint's near edge 2 mm ahead of the tip
  p.skin.center_x_m = centre.x();
  p.skin.center_y_m = centre.y();
  surface::SurfaceParameters sp;
  sp.shape = shape;
  sp.ref_x_m = centre.x();
  sp.ref_y_m = centre.y();
  if (shape == surface::Shape::kCylinder) {
    sp.radius_m = 0.06;
    sp.axis_azimuth_rad = std::atan2(dir.y(), dir.x());  // crest line along the sweep
  } else if (shape == surface::Shape::kHeightField) {
    sp.num_bumps = 1;
    sp.bumps[0] = surface::Bump{centre.x(), centre.y(), 0.002, 0.015};
  }
  p.skin.surface = surface::Surface(sp);
  p.q_initial = q0;
  p.force_guard_n = guard_on ? kPathGuardN : 0.0;
  World world(Psm(), p);
  SweepResult r;
  for (int tick = 0; tick < 65; ++tick) {
    JointVector q = q0;
    q[kYaw] = 0.15 * std::min(1.0, tick / 45.0);  // 16 mm sideways over 1.5 s, then held
    const TickRecord& t = world.Tick(q);
    r.peak_n = std::max(r.peak_n, t.normal_force_max_n);
    if (t.verdict == CommandVerdict::kAccepted) r.accepted_uncut++;
  }
  r.limited = world.ForceGuardState().limited_n;
  return r;
}

class SideEntryTest : public ::testing::TestWithParam<surface::Shape> {};

TEST_P(SideEntryTest, IsCutBackToTheGuardLevel) {
  const SweepResult on = SideEntry(GetParam(), true);
  const SweepResult off = SideEntry(GetParam(), false);
  std::printf("[force guard] side entry, shape %d: peak true force %.4f N with the guard (%.2f N + %.2f N), %llu "
              "commands cut; without it %.3f N\n",
              static_cast<int>(GetParam()), on.peak_n, kPathGuardN, kGuardMarginN,
              static_cast<unsigned long long>(on.limited), off.peak_n);
  EXPECT_GT(off.peak_n, 2.0 * kPathGuardN) << "the stream does not reach the skin: no test of the guard";
  EXPECT_LE(on.peak_n, kPathGuardN + kGuardMarginN);
  EXPECT_GT(on.limited, 0u);
  EXPECT_GT(on.accepted_uncut, 0) << "the moves beside the skin were cut too";
}

INSTANTIATE_TEST_SUITE_P(Shapes, SideEntryTest,
                         ::testing::Values(surface::Shape::kPlane, surface::Shape::kCylinder,
                                           surface::Shape::kHeightField));

// Lateral sweep: the tip in light contact (0.3 N) swings between yaw -A and +A, one command per swing held for
// half a second. At both ends the tip is 0.15 mm deep, but the straight joint path between them carries it on an
// arc around the RCM that dips 0.7 mm deep half way (k = 2000 N/m: 1.4 N). An end-point check passes every
// command of this stream.
SweepResult LateralSweep(bool guard_on, double* end_force_n) {
  const double k = 2000.0, A = 0.1, end_depth_m = 0.15e-3;
  const double L = (0.11 + end_depth_m) / std::cos(A);  // RCM to tip
  JointVector q_minus = Home(L - 0.0037);
  q_minus[kYaw] = -A;
  JointVector q_plus = q_minus;
  q_plus[kYaw] = A;
  *end_force_n = k * -TipOf(q_plus).z();
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.skin.stiffness_n_per_m = k;
  p.q_initial = q_minus;
  p.force_guard_n = guard_on ? kPathGuardN : 0.0;
  World world(Psm(), p);
  SweepResult r;
  for (int tick = 0; tick < 15; ++tick) world.Tick(q_minus);  // settle at one end
  for (int swing = 0; swing < 4; ++swing) {
    const JointVector& q = swing % 2 == 0 ? q_plus : q_minus;
    for (int tick = 0; tick < 15; ++tick) {
      const TickRecord& t = world.Tick(q);
      r.peak_n = std::max(r.peak_n, t.normal_force_max_n);
    }
  }
  r.limited = world.ForceGuardState().limited_n;
  return r;
}

TEST(SimWorld, ForceGuardCutsALateralSweepDippingBetweenItsEnds) {
  double end_force = 0.0;
  const SweepResult on = LateralSweep(true, &end_force);
  const SweepResult off = LateralSweep(false, &end_force);
  std::printf("[force guard] lateral sweep, ends at %.3f N: peak true force %.4f N with the guard (%.2f N + %.2f "
              "N), %llu commands cut; without it %.3f N\n",
              end_force, on.peak_n, kPathGuardN, kGuardMarginN, static_cast<unsigned long long>(on.limited),
              off.peak_n);
  EXPECT_LT(end_force, 0.5 * kPathGuardN) << "the ends alone would be cut: not a test of the path";
  EXPECT_GT(off.peak_n, kPathGuardN + 0.2) << "the path does not dip: not a test of the guard";
  EXPECT_LE(on.peak_n, kPathGuardN + kGuardMarginN);
  EXPECT_GT(on.limited, 0u);
}

// (9) The per-command step cap: a command moving a joint further than its velocity cap x one tick x the factor
// from the measured joints is refused and counted, the setpoint untouched; one just inside it is used.
TEST(SimWorld, StepCapRefusesALargerStepAndCountsIt) {
  WorldParameters p = DefaultPsmWorldParameters(Psm(), RcmAboveSkin());
  p.command_step_cap_factor = 1.5;
  World world(Psm(), p);
  const double cap = Psm().VelocityLimits()[kYaw] * 0.033 * 1.5;
  const JointVector setpoint = world.LastStep().setpoint;
  JointVector q = p.q_initial;
  q[kYaw] += 1.01 * cap;
  EXPECT_EQ(world.SetJointTarget(q, 33), CommandVerdict::kRejectedStepTooLarge);
  world.Step();
  EXPECT_EQ(world.LastStep().setpoint, setpoint);
  EXPECT_EQ(world.GuardStatus().rejected_step_n, 1u);
  q[kYaw] = p.q_initial[kYaw] - 0.99 * cap;
  EXPECT_EQ(world.SetJointTarget(q, 33), CommandVerdict::kAccepted);
  EXPECT_EQ(world.GuardStatus().rejected_step_n, 1u);
  // The cap is measured from where the arm is, not from the last setpoint: after the arm got there, the same
  // step again is used.
  for (int k = 0; k < 200; ++k) world.Step();
  q[kYaw] -= 0.99 * cap;
  EXPECT_EQ(world.SetJointTarget(q, 33), CommandVerdict::kAccepted);
}

}  // namespace
}  // namespace hfv::sim
