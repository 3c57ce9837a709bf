#include "force/sensor_fault.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace hfv::force {

SensorFaultInjector::SensorFaultInjector(std::vector<SensorFaultWindow> windows) : windows_(std::move(windows)) {
  for (size_t i = 0; i < windows_.size(); ++i) {
    const auto& w = windows_[i];
    const std::string at = "sensor fault " + std::to_string(i);
    if (!(w.end_ns > w.start_ns)) throw std::invalid_argument(at + ": the window must not be empty");
    if (w.kind == SensorFaultKind::kSpike && !(std::abs(w.spike_n) > 0.0)) {
      throw std::invalid_argument(at + ": a spike fault needs a non-zero spike_n");
    }
    if (w.kind == SensorFaultKind::kSaturate && !(w.saturation_n > 0.0)) {
      throw std::invalid_argument(at + ": a saturation fault needs the sensor's range > 0");
    }
  }
}

bool SensorFaultInjector::Apply(Wrench* reading, int64_t t_ns) {
  const SensorFaultWindow* active = nullptr;
  for (const auto& w : windows_) {
    if (t_ns >= w.start_ns && t_ns < w.end_ns) {
      active = &w;
      break;
    }
  }
  if (active == nullptr) {
    last_clean_ = *reading;
    in_window_ = 0;
    return false;
  }
  Wrench& r = *reading;
  switch (active->kind) {
    case SensorFaultKind::kNaN: r.setConstant(std::numeric_limits<double>::quiet_NaN()); break;
    case SensorFaultKind::kStuck: r = last_clean_; break;
    case SensorFaultKind::kSpike:
      if (in_window_ % 2 == 0) r.head<3>().array() += active->spike_n;
      break;
    case SensorFaultKind::kSaturate:
      for (int i = 0; i < 3; ++i) r[i] = r[i] < 0.0 ? -active->saturation_n : active->saturation_n;
      break;
  }
  in_window_++;
  faulted_++;
  return true;
}

}  // namespace hfv::force
