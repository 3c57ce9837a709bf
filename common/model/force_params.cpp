#include "model/force_params.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "config/config.hpp"

namespace hfv::model {
namespace {

// Library field -> config field, for the error message. Longest library names first where one contains another.
struct FieldMap {
  const char* library;
  const char* config;
};

constexpr FieldMap kSensorFields[] = {
    {"input_period_s", "sim.physics_step_s"},
    {"rate_hz", "force_sensor.rate_hz"},
    {"bias", "force_sensor.bias"},
    {"noise_sigma_force_n", "force_sensor.noise_sigma_force_n"},
    {"noise_sigma_torque_nm", "force_sensor.noise_sigma_torque_n_m"},
    {"saturation_force_n", "force_sensor.saturation_force_n"},
    {"saturation_torque_nm", "force_sensor.saturation_torque_n_m"},
    {"quantisation_force_n", "force_sensor.quantisation_force_n"},
    {"quantisation_torque_nm", "force_sensor.quantisation_torque_n_m"},
};

constexpr FieldMap kConditionerFields[] = {
    {"sample_period_s", "force_sensor.rate_hz"},
    {"filter_cutoff_hz", "force_sensor.filter_cutoff_hz"},
    {"filter_damping_ratio", "force_sensor.filter_damping_ratio"},
    {"tare_window_s", "force_sensor.tare_window_s"},
    {"stale_timeout_s", "force_sensor.stale_timeout_s"},
    {"saturation_force_n", "force_sensor.saturation_force_n"},
    {"saturation_torque_nm", "force_sensor.saturation_torque_n_m"},
    {"stuck_window_s", "force_sensor.stuck_window_s"},
    {"spike_rate_n_per_s", "force_sensor.spike_rate_n_per_s"},
    {"spike_margin_n", "force_sensor.noise_sigma_force_n"},
    {"contact_threshold_n", "controller.contact_threshold_fraction"},
};

template <size_t N>
[[noreturn]] void Translate(const config::System& s, const std::string& what, const FieldMap (&map)[N]) {
  std::string path = "force_sensor";
  for (const FieldMap& m : map) {
    if (what.find(std::string(": ") + m.library) != std::string::npos) {
      path = m.config;
      break;
    }
  }
  throw config::ConfigError("profile '" + s.name() + "'",
                            {config::Issue{0, 0, path, "rejected by hfv::force: " + what}});
}

}  // namespace

force::ForceChainParams MakeForceChainParams(const config::System& s) {
  const auto& fs = s.force_sensor();
  force::ForceChainParams p;
  force::SensorModelParams& m = p.sensor;
  m.rate_hz = fs.rate_hz();
  m.input_period_s = s.sim().physics_step_s();
  for (int i = 0; i < 6 && i < fs.bias_size(); ++i) m.bias[i] = fs.bias(i);
  m.noise_sigma_force_n = fs.noise_sigma_force_n();
  m.noise_sigma_torque_nm = fs.noise_sigma_torque_n_m();
  m.saturation_force_n = fs.saturation_force_n();
  m.saturation_torque_nm = fs.saturation_torque_n_m();
  m.quantisation_force_n = fs.quantisation_force_n();
  m.quantisation_torque_nm = fs.quantisation_torque_n_m();
  m.seed = force::ForceNoiseSeed(s.sim().random_seed());
  try {
    force::ValidateSensorModelParams(m);
  } catch (const std::invalid_argument& e) {
    Translate(s, e.what(), kSensorFields);
  }

  force::ConditionerParams& c = p.conditioner;
  c.sample_period_s = 1.0 / fs.rate_hz();
  c.filter_cutoff_hz = fs.filter_cutoff_hz();
  c.filter_damping_ratio = fs.filter_damping_ratio();
  c.tare_window_s = fs.tare_window_s();
  c.stale_timeout_s = fs.stale_timeout_s();
  c.saturation_force_n = fs.saturation_force_n();
  c.saturation_torque_nm = fs.saturation_torque_n_m();
  c.stuck_window_s = fs.noise_sigma_force_n() > fs.quantisation_force_n() ? fs.stuck_window_s() : 0.0;
  c.spike_rate_n_per_s = fs.spike_rate_n_per_s();
  c.spike_margin_n = 6.0 * std::sqrt(2.0) * fs.noise_sigma_force_n() + 2.0 * fs.quantisation_force_n();
  c.contact_threshold_n = std::max(s.controller().contact_threshold_fraction() * s.task().f_d_n(),
                                   s.controller().contact_threshold_min_n());
  try {
    force::ValidateConditionerParams(c);
  } catch (const std::invalid_argument& e) {
    Translate(s, e.what(), kConditionerFields);
  }
  for (int i = 0; i < fs.inject_fault_size(); ++i) {
    const auto& f = fs.inject_fault(i);
    force::SensorFaultWindow w;
    switch (f.kind()) {
      case config::SENSOR_NAN: w.kind = force::SensorFaultKind::kNaN; break;
      case config::SENSOR_STUCK: w.kind = force::SensorFaultKind::kStuck; break;
      case config::SENSOR_SPIKE: w.kind = force::SensorFaultKind::kSpike; break;
      default: w.kind = force::SensorFaultKind::kSaturate; break;
    }
    w.start_ns = std::llround(f.start_s() * 1e9);
    w.end_ns = w.start_ns + std::llround(f.duration_s() * 1e9);
    w.spike_n = f.spike_n();
    w.saturation_n = fs.saturation_force_n();
    if (w.kind == force::SensorFaultKind::kSpike && !(std::abs(w.spike_n) > 0.0)) {
      throw config::ConfigError(
          "profile '" + s.name() + "'",
          {config::Issue{0, 0, "force_sensor.inject_fault[" + std::to_string(i) + "].spike_n",
                         "a SENSOR_SPIKE fault needs a non-zero spike_n"}});
    }
    p.faults.push_back(w);
  }
  return p;
}

}  // namespace hfv::model
