// The whole force chain of hfv-force, sensor model then conditioner. Its parameters from the system config:
// model::MakeForceChainParams (common/model/force_params.hpp).
//
//   true wrench (PSM1/raw_cf, physics rate) -> SensorModel (bias, noise, quantisation, saturation, rate)
//     -> SensorFaultInjector (force_sensor.inject_fault; nothing in a normal run)
//     -> Conditioner (tare, low-pass, health, contact) -> PSM1/body/measured_cf
//
// The constructor is configure-time only (allocates, throws); ForceChain's per-sample functions are real-time safe.
#pragma once

#include <cstdint>

#include <vector>

#include "force/conditioner.hpp"
#include "force/sensor_fault.hpp"
#include "force/sensor_model.hpp"

namespace hfv::force {

struct ForceChainParams {
  SensorModelParams sensor;
  ConditionerParams conditioner;
  std::vector<SensorFaultWindow> faults;
};

/// The seed of the sensor noise: sim.random_seed mixed (SplitMix64) with a stream constant of the force sensor,
/// so that other generators seeded from the same sim.random_seed do not draw the same numbers.
uint64_t ForceNoiseSeed(uint64_t random_seed);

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
