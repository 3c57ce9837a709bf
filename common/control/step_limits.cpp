#include "control/step_limits.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace hfv::control {

StepLimits DefaultStepLimits() {
  StepLimits l;
  l.max_translation_m = 1e-3;  // 30 mm/s at 30 Hz: a tenth of the simulators' 0.2-0.4 m/s cap
  l.max_rotation_rad = 0.02;   // 0.6 rad/s: well below the 1-5 rad/s caps
  return l;
}

void ValidateStepLimits(const StepLimits& limits, const char* owner) {
  auto check = [owner](const char* field, double value) {
    if (!std::isfinite(value) || value <= 0.0) {
      std::ostringstream os;
      os << owner << "." << field << " = " << value << ", expected finite and > 0";
      throw std::invalid_argument(os.str());
    }
  };
  check("limits.max_translation_m", limits.max_translation_m);
  check("limits.max_rotation_rad", limits.max_rotation_rad);
}

double LimitStep(const StepLimits& limits, frames::Vec6* step) {
  const double t = step->head<3>().norm();
  const double r = step->tail<3>().norm();
  double scale = 1.0;
  if (t > limits.max_translation_m) scale = std::min(scale, limits.max_translation_m / t);
  if (r > limits.max_rotation_rad) scale = std::min(scale, limits.max_rotation_rad / r);
  if (scale < 1.0) *step *= scale;
  return scale;
}

const char* ToString(LawStatus status) {
  switch (status) {
    case LawStatus::kOk:
      return "ok";
    case LawStatus::kBadInput:
      return "bad_input";
    case LawStatus::kIllConditioned:
      return "ill_conditioned";
  }
  return "unknown";
}

}  // namespace hfv::control
