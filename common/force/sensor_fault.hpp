// Faults injected into F/T sensor readings (force_sensor.inject_fault; docs/FAULTS.md): NaN, stuck, spikes and
// saturation over windows of sim time, applied to each reading after the sensor model and before the
// conditioner, so that hfv-force's health checks, the controller's hold and the supervisor's hold are exercised
// on the real processes. Configure-time: the constructor validates; Apply is real-time safe.
#pragma once

#include <cstdint>
#include <vector>

#include "force/sensor_model.hpp"

namespace hfv::force {

enum class SensorFaultKind { kNaN, kStuck, kSpike, kSaturate };

struct SensorFaultWindow {
  SensorFaultKind kind = SensorFaultKind::kNaN;
  int64_t start_ns = 0;
  int64_t end_ns = 0;           ///< exclusive
  double spike_n = 0.0;         ///< kSpike: added to each force axis of every other reading
  double saturation_n = 0.0;    ///< kSaturate: the sensor's range per axis
};

class SensorFaultInjector {
 public:
  SensorFaultInjector() = default;
  /// Throws std::invalid_argument if a window is empty or a spike is 0.
  explicit SensorFaultInjector(std::vector<SensorFaultWindow> windows);

  /// Applies the window active at t_ns (the first one, if they overlap) to `reading`; returns whether one was.
  bool Apply(Wrench* reading, int64_t t_ns);

  uint64_t faulted_readings() const { return faulted_; }
  bool empty() const { return windows_.empty(); }

 private:
  std::vector<SensorFaultWindow> windows_;
  Wrench last_clean_ = Wrench::Zero();  // the last reading outside every window (what a stuck sensor repeats)
  uint64_t in_window_ = 0;              // readings inside the current window (spike parity)
  uint64_t faulted_ = 0;
};

}  // namespace hfv::force
