#include "sim/ecm_servo.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hfv::sim {
namespace {

const EcmServoParameters& Checked(const kinematics::ChainModel& model, const EcmServoParameters& p) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("EcmServoParameters." + what); };
  if (!(p.step_s > 0.0) || !std::isfinite(p.step_s)) fail("step_s = " + std::to_string(p.step_s) + ", expected > 0");
  if (p.steps_per_tick < 1) fail("steps_per_tick = " + std::to_string(p.steps_per_tick) + ", expected >= 1");
  if (p.q_initial.size() != model.NumJoints()) {
    fail("q_initial: size " + std::to_string(p.q_initial.size()) + ", expected " + std::to_string(model.NumJoints()));
  }
  if (!p.q_initial.allFinite() || !kinematics::WithinLimits(model, p.q_initial)) {
    fail("q_initial: not finite or outside the ECM's joint limits");
  }
  for (int i = 0; i < model.NumJoints(); ++i) {
    if (!(model.VelocityLimits()[i] > 0.0)) {
      fail("the ECM chain's velocity cap of joint " + std::to_string(i) + ": expected > 0");
    }
  }
  return p;
}

}  // namespace

EcmServo::EcmServo(const kinematics::ChainModel& model, EcmServoParameters parameters, const frames::Pose& X_WC_initial)
    : model_(model),
      parameters_(Checked(model, parameters)),
      guard_(guard::ChainGuardParameters(model_, parameters_.watchdog_s, parameters_.limit_policy,
                                         parameters_.command_step_cap_factor, parameters_.step_s,
                                         parameters_.steps_per_tick),
             0.0),
      kin_(model_),
      n_(model_.NumJoints()),
      q_(parameters_.q_initial),
      v_(kinematics::JointVector::Zero(n_)),
      q_initial_(parameters_.q_initial),
      sp_start_(parameters_.q_initial),
      sp_end_(parameters_.q_initial),
      sp_(parameters_.q_initial),
      scratch_(parameters_.q_initial),
      X_WE_(parameters_.X_WE),
      X_WC_initial_(X_WC_initial) {
  if (kinematics::ForwardKinematics(model_, q_, kin_) != kinematics::KinematicsStatus::kOk) {
    throw std::invalid_argument("EcmServoParameters.q_initial: forward kinematics failed");
  }
  X_EC_initial_ = kin_.X_BT;
  const frames::Pose fk = X_WE_ * X_EC_initial_;
  if (!(fk.matrix() - X_WC_initial_.matrix()).allFinite() ||
      (fk.matrix() - X_WC_initial_.matrix()).cwiseAbs().maxCoeff() > 1e-9) {
    throw std::invalid_argument("EcmServo: X_WC_initial differs from X_WE * FK_ecm(q_initial) by more than 1e-9");
  }
  X_EC_ = X_EC_initial_;
  X_WC_ = X_WC_initial_;
}

guard::CommandVerdict EcmServo::SetTarget(const kinematics::JointRef& q_target, int steps) {
  const guard::CommandVerdict v = guard_.Submit(q_target, Time_s(), q_, scratch_);
  if (!guard::IsUsable(v)) return v;
  commanded_ = true;
  sp_start_ = sp_;
  sp_end_ = scratch_;  // finite and within the limits (the guard clamps)
  sp_k_ = 0;
  sp_n_ = std::max(1, steps);
  return v;
}

void EcmServo::Step() {
  const double now = Time_s();
  const bool asked = hold_now_ && guard_.BeginHold(now, q_);
  hold_now_ = false;
  // Never watched before its first usable command: the held ECM stays exactly where it was put.
  if (asked || (commanded_ && guard_.Update(now, q_))) {
    sp_start_ = guard_.Status().hold_q;  // latched once; the setpoint stays there until a new command
    sp_end_ = sp_start_;
    sp_k_ = sp_n_ = 1;
  }
  if (sp_k_ < sp_n_) {
    ++sp_k_;
    const double s = static_cast<double>(sp_k_) / static_cast<double>(sp_n_);
    sp_ = sp_k_ == sp_n_ ? sp_end_ : kinematics::JointVector(sp_start_ + (sp_end_ - sp_start_) * s);
  } else {
    sp_ = sp_end_;
  }
  const double dt = parameters_.step_s;
  bool moved = false;
  for (int i = 0; i < n_; ++i) {
    const double cap = model_.VelocityLimits()[i] * dt;
    const double e = sp_[i] - q_[i];
    const double q_new = e > cap ? q_[i] + cap : e < -cap ? q_[i] - cap : sp_[i];
    v_[i] = (q_new - q_[i]) / dt;
    moved = moved || q_new != q_[i];
    q_[i] = q_new;
  }
  ++steps_;
  if (moved) UpdatePose();
}

void EcmServo::UpdatePose() {
  if (q_ == q_initial_) {  // back where it started: the caller's pose, bit for bit
    X_EC_ = X_EC_initial_;
    X_WC_ = X_WC_initial_;
    return;
  }
  if (kinematics::ForwardKinematics(model_, q_, kin_) != kinematics::KinematicsStatus::kOk) return;  // keeps the last
  X_EC_ = kin_.X_BT;
  X_WC_ = X_WE_ * X_EC_;
}

}  // namespace hfv::sim
