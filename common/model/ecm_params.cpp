#include "model/ecm_params.hpp"

#include <stdexcept>
#include <string>

#include "config/config.hpp"

namespace hfv::model {
namespace {

// "EcmViewLawParams.velocity_max[2] (insertion) is ..." -> "ecm_view.velocity_max[2]"; max_dt_s is the tick.
std::string ConfigField(const std::string& what) {
  const std::string prefix = "EcmViewLawParams.";
  const size_t at = what.find(prefix);
  if (at == std::string::npos) return "ecm_view";
  const size_t begin = at + prefix.size();
  const size_t end = what.find_first_of(" (", begin);
  const std::string field = what.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
  if (field == "max_dt_s") return "sim.steps_per_tick";
  return "ecm_view." + field;
}

}  // namespace

ecm::EcmViewLawParams MakeEcmViewLawParams(const config::System& s, const kinematics::ChainModel& ecm_chain,
                                           const camera::Intrinsics& intrinsics, double tick_s) {
  const config::EcmView& v = s.ecm_view();
  ecm::EcmViewLawParams p;
  p.region_u_min = v.region_u_min();
  p.region_u_max = v.region_u_max();
  p.region_v_min = v.region_v_min();
  p.region_v_max = v.region_v_max();
  p.working_distance_m = v.working_distance_m();
  p.deadband_px = v.deadband_px();
  p.depth_deadband_m = v.depth_deadband_m();
  p.border_margin_px = v.border_margin_px();
  p.recentre_clearance_px = v.recentre_clearance_px();
  p.image_gain_per_s = v.image_gain_per_s();
  p.depth_gain_per_s = v.depth_gain_per_s();
  for (int i = 0; i < ecm::kEcmJoints; ++i) {
    p.velocity_max[i] = i < v.velocity_max_size() ? v.velocity_max(i) : 0.0;
    p.acceleration_max[i] = i < v.acceleration_max_size() ? v.acceleration_max(i) : 0.0;
  }
  p.singular_value_threshold = v.singular_value_threshold();
  p.damping_max = v.damping_max();
  p.blocked_fraction = v.blocked_fraction();
  p.max_dt_s = tick_s;
  try {
    ecm::ValidateEcmViewLawParams(p, ecm_chain, intrinsics);
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError("profile '" + s.name() + "'",
                              {config::Issue{0, 0, ConfigField(e.what()), std::string("rejected by hfv::ecm: ") + e.what()}});
  }
  return p;
}

}  // namespace hfv::model
