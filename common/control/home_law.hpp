// The home-pose law (supervisor mode 0): a proportional pose law that returns the tool to a home pose.
//
//   e_R = PoseErrorInBase(X_RT, X_RT_home)  (position and axis-angle errors, RCM axes)
//   e_T = (R_RT^T e_R.v, R_RT^T e_R.w)      (the same errors in tool axes)
//   step = H e_T (per tool axis), limited (StepLimits), X_RT <- X_RT * exp(step).
//
// Real-time safety: the constructor validates and may throw std::invalid_argument; Step() allocates nothing,
// never throws, and returns a status.
#pragma once

#include "control/step_limits.hpp"
#include "frames/frames.hpp"

namespace hfv::control {

struct HomeParams {
  frames::Vec6 gain_T = frames::Vec6::Zero();  // H per tool axis (vx, vy, vz, wx, wy, wz) [fraction per tick]
  StepLimits limits;
};

/// H = diag([1 1 1 0.1 0.1 0.1] * 1e-1): the report's home gain (docs/METHOD.md §Parity). With a converged IK each
/// tick this is the fraction of the remaining error removed per 33 ms tick: position time constant ~10 ticks (0.33
/// s), rotation ~100 ticks (3.3 s), gentle because homing moves the tool through free space with large rotations.
/// Limits: DefaultStepLimits().
HomeParams DefaultHomeParams();

/// Throws std::invalid_argument naming the field: gains finite and in [0, 1] (a converged IK makes a gain above 1
/// overshoot), limits positive.
void ValidateHomeParams(const HomeParams& p);

struct HomeOutput {
  frames::Vec6 step_T = frames::Vec6::Zero();       // step applied (tool tip, tool axes) [m, rad]
  frames::Pose X_RT_next = frames::Pose::Identity(); // new target pose of the tool in R
  double position_error_m = 0.0;                    // |p_home - p| before the step
  double rotation_error_rad = 0.0;                  // angle of R_home R^T before the step
  bool saturated = false;                           // the step was scaled by the limits
};

class HomeLaw {
 public:
  explicit HomeLaw(const HomeParams& p);  // validates; throws std::invalid_argument
  const HomeParams& params() const { return p_; }

  /// One tick. X_RT: current tool pose in R; X_RT_home: home pose in R. kBadInput (hold: X_RT_next = X_RT) if a
  /// pose is not finite or not a rotation.
  LawStatus Step(const frames::Pose& X_RT, const frames::Pose& X_RT_home, HomeOutput* out) const;

 private:
  HomeParams p_;
};

}  // namespace hfv::control
