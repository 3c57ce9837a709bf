#include "force/conditioner.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::force {
namespace {

constexpr double kPi = 3.14159265358979323846;

[[noreturn]] void Reject(const char* who, const std::string& field, double value, const std::string& expected) {
  std::ostringstream os;
  os << who << ": " << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

void CheckPositive(const std::string& field, double value) {
  if (!std::isfinite(value) || !(value > 0.0)) Reject("force conditioner", field, value, "> 0 and finite");
}

}  // namespace

LowPassCoefficients DesignLowPass2(double cutoff_hz, double damping_ratio, double sample_period_s) {
  if (!std::isfinite(sample_period_s) || !(sample_period_s > 0.0)) {
    Reject("low-pass", "sample_period_s", sample_period_s, "> 0 and finite");
  }
  const double nyquist_hz = 0.5 / sample_period_s;
  if (!std::isfinite(cutoff_hz) || !(cutoff_hz > 0.0) || !(cutoff_hz < nyquist_hz)) {
    Reject("low-pass", "filter_cutoff_hz", cutoff_hz, "in (0, " + std::to_string(nyquist_hz) + ") Hz (below Nyquist)");
  }
  if (!std::isfinite(damping_ratio) || !(damping_ratio > 0.0)) {
    Reject("low-pass", "filter_damping_ratio", damping_ratio, "> 0 and finite");
  }
  const double wn = 2.0 * kPi * cutoff_hz;
  // s = K (1 - z^-1) / (1 + z^-1) with K = wn / tan(wn T / 2): the digital filter at wn equals the analogue one.
  const double k = wn / std::tan(0.5 * wn * sample_period_s);
  const double a0 = k * k + 2.0 * damping_ratio * wn * k + wn * wn;
  LowPassCoefficients c;
  c.b0 = wn * wn / a0;
  c.b1 = 2.0 * c.b0;
  c.b2 = c.b0;
  c.a1 = (2.0 * wn * wn - 2.0 * k * k) / a0;
  c.a2 = (k * k - 2.0 * damping_ratio * wn * k + wn * wn) / a0;
  return c;
}

void LowPass2::Reset(const Wrench& x) {
  y_ = x;
  s2_ = (c_.b2 - c_.a2) * x;
  s1_ = (c_.b1 - c_.a1) * x + s2_;
}

const Wrench& LowPass2::Step(const Wrench& x) {
  y_ = c_.b0 * x + s1_;
  s1_ = c_.b1 * x - c_.a1 * y_ + s2_;
  s2_ = c_.b2 * x - c_.a2 * y_;
  return y_;
}

void ValidateConditionerParams(const ConditionerParams& p) {
  CheckPositive("sample_period_s", p.sample_period_s);
  (void)DesignLowPass2(p.filter_cutoff_hz, p.filter_damping_ratio, p.sample_period_s);
  if (!std::isfinite(p.filter_damping_ratio) || p.filter_damping_ratio < 0.1 || p.filter_damping_ratio > 2.0) {
    Reject("force conditioner", "filter_damping_ratio", p.filter_damping_ratio, "in [0.1, 2]");
  }
  if (!std::isfinite(p.tare_window_s) || p.tare_window_s < p.sample_period_s * (1.0 - 1e-9)) {
    Reject("force conditioner", "tare_window_s", p.tare_window_s,
           ">= one sample (" + std::to_string(p.sample_period_s) + " s)");
  }
  CheckPositive("stale_timeout_s", p.stale_timeout_s);
  CheckPositive("saturation_force_n", p.saturation_force_n);
  CheckPositive("saturation_torque_nm", p.saturation_torque_nm);
  if (!std::isfinite(p.stuck_window_s) || p.stuck_window_s < 0.0 ||
      (p.stuck_window_s > 0.0 && p.stuck_window_s < 2.0 * p.sample_period_s * (1.0 - 1e-9))) {
    Reject("force conditioner", "stuck_window_s", p.stuck_window_s,
           "0 (off) or >= two samples (" + std::to_string(2.0 * p.sample_period_s) + " s)");
  }
  CheckPositive("spike_rate_n_per_s", p.spike_rate_n_per_s);
  if (!std::isfinite(p.spike_margin_n) || p.spike_margin_n < 0.0) {
    Reject("force conditioner", "spike_margin_n", p.spike_margin_n, ">= 0 and finite");
  }
  if (!std::isfinite(p.contact_threshold_n) || p.contact_threshold_n < 0.0) {
    Reject("force conditioner", "contact_threshold_n", p.contact_threshold_n, ">= 0 and finite");
  }
}

namespace {
const ConditionerParams& Validated(const ConditionerParams& p) {
  ValidateConditionerParams(p);
  return p;
}
}  // namespace

Conditioner::Conditioner(const ConditionerParams& params)
    : params_(Validated(params)),
      filter_(DesignLowPass2(params.filter_cutoff_hz, params.filter_damping_ratio, params.sample_period_s)) {
  tare_samples_ = std::max(1, static_cast<int>(std::lround(params_.tare_window_s / params_.sample_period_s)));
  stuck_samples_ = params_.stuck_window_s > 0.0
                       ? std::max(2, static_cast<int>(std::lround(params_.stuck_window_s / params_.sample_period_s)))
                       : 0;
  stale_ns_ = std::llround(params_.stale_timeout_s * 1e9);
}

void Conditioner::RequestTare() {
  taring_ = true;
  tare_sum_.setZero();
  tare_count_ = 0;
}

void Conditioner::Push(const Wrench& x, int64_t t_ns) {
  ++samples_;
  if (have_reading_ && t_ns - last_reading_ns_ > stale_ns_) events_ |= health::kStale;
  have_reading_ = true;
  last_reading_ns_ = t_ns;

  if (!x.allFinite()) {
    events_ |= health::kNaN;
    ++non_finite_;
    if (have_accepted_) filter_.Step(last_accepted_);  // hold: keeps the filter's time base, never the NaN
    return;
  }

  for (int i = 0; i < 6; ++i) {
    const double sat = i < 3 ? params_.saturation_force_n : params_.saturation_torque_nm;
    if (std::abs(x[i]) >= sat) {
      events_ |= health::kSaturated;
      break;
    }
  }

  if (stuck_samples_ > 0) {
    if (have_finite_ && x.head<3>() == last_finite_.head<3>()) {
      ++equal_run_;
    } else {
      equal_run_ = 0;
    }
  }
  have_finite_ = true;
  last_finite_ = x;

  if (!have_accepted_) {
    filter_.Reset(x);
    have_accepted_ = true;
    last_accepted_ = x;
    last_accepted_ns_ = t_ns;
    Accept(x);
    return;
  }

  const double dt_s = static_cast<double>(t_ns - last_accepted_ns_) * 1e-9;
  const double limit = params_.spike_rate_n_per_s * dt_s + params_.spike_margin_n;
  const bool jump = ((x.head<3>() - last_accepted_.head<3>()).cwiseAbs().array() > limit).any();
  if (jump) {
    events_ |= health::kSpike;
    ++spikes_;
    if (spike_run_ < kMaxSpikeRun) {
      ++spike_run_;
      filter_.Step(last_accepted_);
      return;
    }
  }
  spike_run_ = 0;
  last_accepted_ = x;
  last_accepted_ns_ = t_ns;
  filter_.Step(x);
  Accept(x);
}

// A reading that entered the filter: contact flag and tare.
void Conditioner::Accept(const Wrench& x) {
  in_contact_ = tared_ && filter_.Output()[2] - bias_[2] > params_.contact_threshold_n;
  if (!taring_) return;
  if (in_contact_) {  // a re-tare waits for the tool to be free for a whole window
    tare_sum_.setZero();
    tare_count_ = 0;
    return;
  }
  tare_sum_ += x;
  if (++tare_count_ >= tare_samples_) {
    bias_ = tare_sum_ / static_cast<double>(tare_count_);
    tared_ = true;
    taring_ = false;
    ++tares_;
    in_contact_ = filter_.Output()[2] - bias_[2] > params_.contact_threshold_n;
  }
}

ConditionedWrench Conditioner::Report(int64_t now_ns) {
  ConditionedWrench out;
  uint32_t flags = events_;
  if (!have_reading_ || now_ns - last_reading_ns_ > stale_ns_) flags |= health::kStale;
  if (stuck_samples_ > 0 && have_finite_ && equal_run_ + 1 >= stuck_samples_) flags |= health::kStuck;
  if (!tared_) flags |= health::kNotTared;
  out.wrench = filter_.Output() - bias_;
  out.bias = bias_;
  out.health_flags = flags;
  out.healthy = flags == 0;
  out.in_contact = in_contact_;
  out.tared = tared_;
  out.taring = taring_;
  out.samples = samples_;
  out.last_sample_ns = have_reading_ ? last_reading_ns_ : 0;
  events_ = 0;
  samples_ = 0;
  return out;
}

}  // namespace hfv::force
