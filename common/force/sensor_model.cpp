#include "force/sensor_model.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::force {
namespace {

[[noreturn]] void Reject(const std::string& field, double value, const std::string& expected) {
  std::ostringstream os;
  os << "force sensor model: " << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

void CheckRange(const std::string& field, double value, double lo, double hi) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    std::ostringstream os;
    os << "in [" << lo << ", " << hi << "]";
    Reject(field, value, os.str());
  }
}

double QuantiseClip(double x, double q, double sat) {
  if (!std::isfinite(x)) return x;
  if (q > 0.0) x = q * std::round(x / q);
  return std::clamp(x, -sat, sat);
}

}  // namespace

void ValidateSensorModelParams(const SensorModelParams& p) {
  CheckRange("input_period_s", p.input_period_s, 1e-6, 1.0);
  CheckRange("rate_hz", p.rate_hz, 1.0, 1e6);
  if (p.rate_hz * p.input_period_s > 1.0 + 1e-9) {
    Reject("rate_hz", p.rate_hz,
           "at most the input rate 1 / input_period_s = " + std::to_string(1.0 / p.input_period_s) +
               " Hz (the model holds or decimates, it does not invent samples)");
  }
  for (int i = 0; i < 6; ++i) CheckRange("bias[" + std::to_string(i) + "]", p.bias[i], -10.0, 10.0);
  CheckRange("noise_sigma_force_n", p.noise_sigma_force_n, 0.0, 1.0);
  CheckRange("noise_sigma_torque_nm", p.noise_sigma_torque_nm, 0.0, 0.1);
  if (!(p.saturation_force_n > 0.0) || !std::isfinite(p.saturation_force_n)) {
    Reject("saturation_force_n", p.saturation_force_n, "> 0 and finite");
  }
  if (!(p.saturation_torque_nm > 0.0) || !std::isfinite(p.saturation_torque_nm)) {
    Reject("saturation_torque_nm", p.saturation_torque_nm, "> 0 and finite");
  }
  CheckRange("quantisation_force_n", p.quantisation_force_n, 0.0, p.saturation_force_n);
  CheckRange("quantisation_torque_nm", p.quantisation_torque_nm, 0.0, p.saturation_torque_nm);
}

SensorModel::SensorModel(const SensorModelParams& params) : params_(params), gen_(params.seed) {
  ValidateSensorModelParams(params_);
  period_ns_ = std::llround(1e9 / params_.rate_hz);
  half_input_ns_ = std::llround(0.5e9 * params_.input_period_s);
}

double SensorModel::Normal() {
  if (have_spare_) {
    have_spare_ = false;
    return spare_;
  }
  constexpr double kTwoPi = 6.283185307179586476925;
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  const double u1 = 1.0 - static_cast<double>(gen_() >> 11) * kScale;  // (0, 1]
  const double u2 = static_cast<double>(gen_() >> 11) * kScale;        // [0, 1)
  const double r = std::sqrt(-2.0 * std::log(u1));
  spare_ = r * std::sin(kTwoPi * u2);
  have_spare_ = true;
  return r * std::cos(kTwoPi * u2);
}

Wrench SensorModel::Measure(const Wrench& true_S) {
  Wrench out;
  for (int i = 0; i < 6; ++i) {
    const bool force = i < 3;
    const double sigma = force ? params_.noise_sigma_force_n : params_.noise_sigma_torque_nm;
    const double n = Normal();  // drawn for every axis, so that the stream does not depend on the sigmas
    out[i] = QuantiseClip(true_S[i] + params_.bias[i] + sigma * n,
                          force ? params_.quantisation_force_n : params_.quantisation_torque_nm,
                          force ? params_.saturation_force_n : params_.saturation_torque_nm);
  }
  return out;
}

bool SensorModel::Step(const Wrench& true_S, int64_t t_ns, Wrench* reading) {
  if (!started_) {
    started_ = true;
    next_ns_ = t_ns;
  }
  // The true sample nearest to the sensor's sampling instant next_ns_.
  if (t_ns < next_ns_ - half_input_ns_) return false;
  *reading = Measure(true_S);
  next_ns_ += period_ns_;
  if (next_ns_ - half_input_ns_ <= t_ns) next_ns_ = t_ns + period_ns_;  // after a gap: restart, never burst
  return true;
}

}  // namespace hfv::force
