// ForceChainParams of hfv-force (common/force) from the validated system config.
// Not real-time safe: allocates and may throw; call it at configure time.
#pragma once

#include "config/system_config.hpp"
#include "force/force_chain.hpp"

namespace hfv::model {

/// From a validated System (hfv::config::LoadSystemConfig or ValidateSystemOrThrow):
///   sensor: force_sensor.{rate_hz, bias, noise_*, saturation_*, quantisation_*}, sim.physics_step_s as the
///           input period, force::ForceNoiseSeed(sim.random_seed);
///   conditioner: sample period 1 / force_sensor.rate_hz, force_sensor.{filter_*, tare_window_s,
///           stale_timeout_s, saturation_*, stuck_window_s, spike_rate_n_per_s}; the stuck check is off (0)
///           unless noise_sigma_force_n > quantisation_force_n (only then must a healthy sensor's readings
///           vary); spike_margin_n = 6 sqrt(2) noise_sigma_force_n + 2 quantisation_force_n (the difference of
///           two noisy readings stays within it); contact_threshold_n =
///           max(controller.contact_threshold_fraction * task.f_d_n, controller.contact_threshold_min_n);
///   faults: force_sensor.inject_fault (saturation at force_sensor.saturation_force_n).
/// Throws hfv::config::ConfigError naming the config field when the force library rejects a value.
force::ForceChainParams MakeForceChainParams(const config::System& system);

}  // namespace hfv::model
