#include "model/supervisor_params.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace hfv::model {

supervisor::Params MakeSupervisorParams(const config::System& system) {
  supervisor::Params p;
  const auto& task = system.task();
  const int layout_count = static_cast<int>(config::SpotCount(system.spots()));
  p.spot_count = layout_count;
  if (task.spots_to_visit() > 0) p.spot_count = std::min(layout_count, static_cast<int>(task.spots_to_visit()));
  if (p.spot_count < 1 || p.spot_count > supervisor::kMaxSpots) {
    throw std::invalid_argument("spots / task.spots_to_visit: " + std::to_string(p.spot_count) +
                                " spots to visit, expected 1.." + std::to_string(supervisor::kMaxSpots));
  }
  p.f_d_n = task.f_d_n();
  p.f_max_n = task.f_max_n();
  if (!(p.f_d_n >= 0) || !(p.f_max_n > p.f_d_n * (1 + p.sample_band_fraction))) {
    throw std::invalid_argument("task.f_d_n = " + std::to_string(p.f_d_n) + ", task.f_max_n = " +
                                std::to_string(p.f_max_n) + ": expected 0 <= f_d and f_max above the dwell band");
  }
  p.dwell_s = task.dwell_s();
  p.servo_timeout_s = task.servo_timeout_s();
  p.home_timeout_s = task.home_timeout_s();
  p.max_retries = task.max_retries();
  p.servo_error_threshold_px = task.servo_error_threshold_px();
  p.force_guard_lookahead_s = task.force_guard_lookahead_s();
  p.hold_fault_s = task.hold_fault_s();
  const auto& jaw = system.psm().jaw();
  p.jaw_rest_rad = jaw.position_rad();
  p.jaw_closed_rad = jaw.lower_rad();
  p.jaw_open_rad = std::min(jaw.upper_rad(), jaw.position_rad() + 0.5);
  p.resume_check_timeout_s = p.dwell_s + 2.0;
  p.config_name = system.name();
  return p;
}

}  // namespace hfv::model
