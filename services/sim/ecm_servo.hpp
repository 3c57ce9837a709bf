// The endoscope (ECM) of hfv-sim: a kinematic joint servo behind the same command guard as the PSM's path, and
// the camera pose from its joints. No Bullet, no DDS.
//
// Frames (docs/METHOD.md §Frames): W world, E the ECM base (its RCM, pose X_WE), C the camera (OpenCV optical).
// The ECM chain's tool frame is the camera (its tool transform is the mount ecm.x_kc), so X_EC = FK_ecm(q) and
// X_WC = X_WE X_EC.
// Units: joint values rad (yaw, pitch, roll) and m (insertion), in the chain's order; sim time in s.
//
// Servo, per physics step of step_s: the setpoint moves linearly from where it was to the command's target over
// the command's steps (the last step lands exactly on the target); each joint then moves toward the setpoint by
// at most its velocity cap x step_s (the chain's VelocityLimits). Kinematic: the ECM touches nothing, so nothing
// pushes back and a joint stops at once.
// Guard (guard::CommandGuard): wrong size or non-finite -> rejected; outside the chain's limits -> rejected or
// clamped (limit_policy); a step from the joints beyond the velocity caps x one tick x command_step_cap_factor ->
// rejected. Watchdog on sim time: once the ECM has had a usable command, no usable command for watchdog_s ->
// hold at the joints of that moment (latched once) until the next usable command. Before its first usable
// command the ECM is not watched: it stays exactly at q_initial and never holds.
//
// Real-time safety: the constructor allocates and throws std::invalid_argument naming the field; the rest
// allocate nothing and never throw. Determinism: pure arithmetic; the same calls give bit-identical results.
#pragma once

#include <cstdint>

#include "frames/frames.hpp"
#include "guard/command_guard.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::sim {

struct EcmServoParameters {
  double step_s = 0.001;    ///< physics step [s], > 0
  int steps_per_tick = 33;  ///< >= 1: one command period, for the step cap
  double watchdog_s = 0.1;  ///< > 0 [s of sim time]
  guard::LimitPolicy limit_policy = guard::LimitPolicy::kReject;
  /// Step cap factor (WorldParameters::command_step_cap_factor): <= 0 off; hfv-sim uses 1 + sim.command_step_margin.
  double command_step_cap_factor = 0.0;
  kinematics::JointVector q_initial;             ///< size N, within the limits (ecm.joint_positions)
  frames::Pose X_WE = frames::Pose::Identity();  ///< ECM base in the world
};

class EcmServo {
 public:
  /// `model`: the ECM chain with the camera mount as its tool transform (model::MakeEcmParameters).
  /// `X_WC_initial`: the camera pose at q_initial as the caller already has it (model::Scene::X_WC); it must
  /// agree with X_WE FK(q_initial) within 1e-9 and is used as it is while the joints are at q_initial, so that
  /// an ECM that never moves gives the camera pose of before, bit for bit. Throws std::invalid_argument.
  EcmServo(const kinematics::ChainModel& model, EcmServoParameters parameters, const frames::Pose& X_WC_initial);

  /// A command: through the guard (see the top); a usable one starts the ECM's watchdog, ends a hold and moves
  /// the setpoint from where it is to the (clamped) target over the next `steps` steps (< 1 counts as 1). A
  /// rejected command changes nothing but its counter. Real-time safe.
  guard::CommandVerdict SetTarget(const kinematics::JointRef& q_target, int steps);

  /// Holds from the next step on (the joints of that moment, latched once) until the next usable command: for
  /// the owner's reasons (a refused commander). Real-time safe.
  void HoldNow() { hold_now_ = true; }

  /// One physics step of step_s. Real-time safe.
  void Step();
  /// `steps` physics steps. Real-time safe.
  void Advance(int steps) {
    for (int k = 0; k < steps; ++k) Step();
  }

  const kinematics::JointVector& Position() const { return q_; }  ///< rad | m
  const kinematics::JointVector& Velocity() const { return v_; }  ///< over the last step, rad/s | m/s
  const frames::Pose& X_EC() const { return X_EC_; }              ///< camera in the ECM base
  const frames::Pose& X_WC() const { return X_WC_; }              ///< camera in the world
  double Time_s() const { return static_cast<double>(steps_) * parameters_.step_s; }
  bool Commanded() const { return commanded_; }  ///< a usable command has been taken
  const guard::CommandGuardStatus& GuardStatus() const { return guard_.Status(); }
  const kinematics::ChainModel& Model() const { return model_; }

 private:
  void UpdatePose();  // X_EC_, X_WC_ from q_

  kinematics::ChainModel model_;
  EcmServoParameters parameters_;
  guard::CommandGuard guard_;
  kinematics::ChainData kin_;
  int n_ = 0;
  kinematics::JointVector q_, v_, q_initial_;
  kinematics::JointVector sp_start_, sp_end_, sp_, scratch_;
  int sp_k_ = 1, sp_n_ = 1;
  std::int64_t steps_ = 0;
  bool commanded_ = false, hold_now_ = false;
  frames::Pose X_WE_, X_WC_initial_, X_EC_initial_, X_EC_, X_WC_;
};

}  // namespace hfv::sim
