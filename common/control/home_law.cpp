#include "control/home_law.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace hfv::control {

HomeParams DefaultHomeParams() {
  HomeParams p;
  // 0.1 of the error per tick in translation and rotation (the report's H turns at 0.01 per tick: a tool tilted
  // onto a sloping skin then takes 18 s to turn back home).
  p.gain_T << 0.1, 0.1, 0.1, 0.1, 0.1, 0.1;
  p.limits = DefaultStepLimits();
  return p;
}

void ValidateHomeParams(const HomeParams& p) {
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(p.gain_T[i]) || p.gain_T[i] < 0.0 || p.gain_T[i] > 1.0) {
      std::ostringstream os;
      os << "home law: gain_T[" << i << "] = " << p.gain_T[i] << ", expected in [0, 1]";
      throw std::invalid_argument(os.str());
    }
  }
  ValidateStepLimits(p.limits, "home law");
}

HomeLaw::HomeLaw(const HomeParams& p) : p_(p) { ValidateHomeParams(p_); }

LawStatus HomeLaw::Step(const frames::Pose& X_RT, const frames::Pose& X_RT_home, HomeOutput* out) const {
  HomeOutput o;
  o.X_RT_next = X_RT;
  if (!frames::IsValidPose(X_RT) || !frames::IsValidPose(X_RT_home)) {
    if (X_RT.matrix().allFinite()) *out = o;
    return LawStatus::kBadInput;
  }
  const frames::Vec6 e_R = frames::PoseErrorInBase(X_RT, X_RT_home);
  const frames::Mat3 R_TR = X_RT.linear().transpose();
  frames::Vec6 e_T;
  e_T.head<3>() = R_TR * e_R.head<3>();
  e_T.tail<3>() = R_TR * e_R.tail<3>();
  o.position_error_m = e_R.head<3>().norm();
  o.rotation_error_rad = e_R.tail<3>().norm();
  o.step_T = p_.gain_T.cwiseProduct(e_T);
  o.saturated = LimitStep(p_.limits, &o.step_T) < 1.0;
  o.X_RT_next = X_RT * frames::ExpSE3(o.step_T);
  *out = o;
  return LawStatus::kOk;
}

}  // namespace hfv::control
