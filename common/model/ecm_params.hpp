// ecm::EcmViewLawParams of hfv-ecm (common/ecm) from the validated system config's ecm_view block, checked against
// the ECM chain and the camera of its Scene. Not real-time safe; throws hfv::config::ConfigError naming the config
// field when a value is rejected.
#pragma once

#include "camera/pinhole.hpp"
#include "config/system_config.hpp"
#include "ecm/view_law.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::model {

/// ecm_view.{region_*, working_distance_m, deadband_px, depth_deadband_m, border_margin_px, recentre_clearance_px,
/// image_gain_per_s, depth_gain_per_s, velocity_max, acceleration_max, singular_value_threshold, damping_max,
/// blocked_fraction}; max_dt_s = `tick_s` (hfv-ecm commands once per tick, the sim spreads it over the tick).
/// Validated by ecm::ValidateEcmViewLawParams with `ecm` (its velocity caps bound velocity_max) and `intrinsics`.
/// Precondition: system.has_ecm_view() (else every field reads 0 and is rejected).
ecm::EcmViewLawParams MakeEcmViewLawParams(const config::System& system, const kinematics::ChainModel& ecm,
                                           const camera::Intrinsics& intrinsics, double tick_s);

}  // namespace hfv::model
