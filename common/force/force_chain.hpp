// The whole force chain of hfv-force, sensor model then conditioner, and its parameters from the system config.
//
//   true wrench (PSM1/raw_cf, physics rate) -> SensorModel (bias, noise, quantisation, saturation, rate)
//     -> SensorFaultInjector (force_sensor.inject_fault; nothing in a normal run)
//     -> Conditioner (tare, low-pass, health, contact) -> PSM1/body/measured_cf
//
// MakeForceChainParams is configure-time only (allocates, throws); ForceChain's per-sample functions are
// real-time safe.
#pragma once

#include <cstdint>

#include <vector>

#include "force/conditioner.hpp"
#include "force/sensor_fault.hpp"
#include "force/sensor_model.hpp"
#include "hfv/config/system.pb.h"

namespace hfv::force {

struct ForceChainParams {
  SensorModelParams sensor;
  ConditionerParams conditioner;
  std::vector<SensorFaultWindow> faults;
};

/// The seed of the sensor noise: sim.random_seed mixed (SplitMix64) with a stream constant of the force sensor,
/// so that other generators seeded from the same sim.random_seed do not draw the same numbers.
uint64_t ForceNoiseSeed(uint64_t random_seed);

/// From a validated System (hfv::config::LoadSystemConfig or ValidateSystemOrThrow):
///   sensor: force_sensor.{rate_hz, bias, noise_*, saturation_*, quantisation_*}, sim.physics_step_s as the
///           input period, ForceNoiseSeed(sim.random_seed);
///   conditioner: sample period 1 / force_sensor.rate_hz, force_sensor.{filter_*, tare_window_s,
///           stale_timeout_s, saturation_*, stuck_window_s, spike_rate_n_per_s}; the stuck check is off (0)
///           unless noise_sigma_force_n > quantisation_force_n (only then must a healthy sensor's readings
///           vary); spike_margin_n = 6 sqrt(2) noise_sigma_force_n + 2 quantisation_force_n (the difference of
///           two noisy readings stays within it); contact_threshold_n =
///           max(controller.contact_threshold_fraction * task.f_d_n, controller.contact_threshold_min_n);
///   faults: force_sensor.inject_fault (saturation at force_sensor.saturation_force_n).
/// Throws hfv::config::ConfigError naming the config field when a library rejects a value.
ForceChainParams MakeForceChainParams(const hfv::config::System& system);

class ForceChain {
 public:
  /// Throws std::invalid_argument naming the library field.
  explicit ForceChain(const ForceChainParams& params)
      : sensor_(params.sensor), faults_(params.faults), conditioner_(params.conditioner) {}

  /// One true sample at t_ns through the sensor model and, when the sensor sampled, the conditioner.
  /// Returns whether a reading was taken. Real-time safe.
  bool PushTrue(const Wrench& true_S, int64_t t_ns) {
    Wrench reading;
    if (!sensor_.Step(true_S, t_ns, &reading)) return false;
    faults_.Apply(&reading, t_ns);
    conditioner_.Push(reading, t_ns);
    return true;
  }
  ConditionedWrench Report(int64_t now_ns) { return conditioner_.Report(now_ns); }
  void RequestTare() { conditioner_.RequestTare(); }

  SensorModel& sensor() { return sensor_; }
  const SensorFaultInjector& faults() const { return faults_; }
  Conditioner& conditioner() { return conditioner_; }
  const Conditioner& conditioner() const { return conditioner_; }

 private:
  SensorModel sensor_;
  SensorFaultInjector faults_;
  Conditioner conditioner_;
};

}  // namespace hfv::force
