// Conditioning of F/T sensor readings in hfv-force: tare, 2nd-order low-pass, health, contact flag.
//
// Input: sensor readings (SensorModel, or a real sensor) in S, (fx, fy, fz [N], tx, ty, tz [N m]), each with its
// time [ns]. Output (Report): the filtered wrench minus the tare bias, the bias, health flags, the contact flag.
//
// Low-pass: per axis wn^2 / (s^2 + 2 zeta wn s + wn^2), wn = 2 pi filter_cutoff_hz, bilinear transform prewarped at
// wn (DesignLowPass2), transposed direct form II, started at the first reading (no start-up ramp), at the nominal
// sample_period_s. The tare bias is subtracted after the filter, so a new tare takes effect at once.
//
// Tare: the bias is the mean of tare_window_s worth of accepted readings. A tare window runs at start and after
// RequestTare(). At start the tool is assumed free (nothing can tell an untared contact from a bias); a later
// tare collects only readings taken out of contact (by the current tare) and restarts its window on contact, so
// it completes once the tool has been free for a whole window. Until the first tare completes, kNotTared is
// set and in_contact is false; a re-tare keeps the previous bias until its window completes.
//
// Health: the health:: bits, per Report; healthy == (health_flags == 0). Contact: the filtered, tared f_z above
// contact_threshold_n (the caller passes max(fraction * f_d, min)).
//
// Real-time safety: the constructor validates (std::invalid_argument naming the field); Push(), Report() and
// RequestTare() allocate nothing and never throw.
#pragma once

#include <Eigen/Core>

#include <cstdint>

#include "force/sensor_model.hpp"

namespace hfv::force {

/// Health bits, equal to idl/hfv.idl's kForceHealth* (hfv-force checks this at compile time).
namespace health {
/// A reading with a non-finite component since the last Report. It never enters the filter or the tare: the
/// filter is fed the last accepted reading instead (hold), so its time base is kept.
inline constexpr uint32_t kNaN = 1;
/// The three force axes have not changed at all over stuck_window_s (0: check off), now.
inline constexpr uint32_t kStuck = 2;
/// Since the last Report, a force axis jumped from the last accepted reading by more than spike_rate_n_per_s * dt
/// + spike_margin_n (dt since that reading). Up to Conditioner::kMaxSpikeRun consecutive such readings are held
/// as outliers (like NaN); the next one is accepted as a real change of level.
inline constexpr uint32_t kSpike = 4;
/// A reading with |f_i| >= saturation_force_n or |t_i| >= saturation_torque_nm since the last Report.
inline constexpr uint32_t kSaturated = 8;
/// No reading for more than stale_timeout_s: at Report time (now - last reading), or a gap that long between two
/// readings since the last Report. Before the first reading: stale.
inline constexpr uint32_t kStale = 16;
/// No tare has completed yet.
inline constexpr uint32_t kNotTared = 32;
}  // namespace health

/// Coefficients of y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2].
struct LowPassCoefficients {
  double b0 = 1.0, b1 = 0.0, b2 = 0.0, a1 = 0.0, a2 = 0.0;
};

/// Bilinear (Tustin) discretisation, prewarped at the cut-off, of wn^2 / (s^2 + 2 zeta wn s + wn^2): the digital
/// response at the cut-off equals the analogue one (-3 dB for zeta = 1/sqrt(2)).
/// Throws std::invalid_argument unless 0 < cutoff_hz < 0.5 / sample_period_s and 0 < damping_ratio.
LowPassCoefficients DesignLowPass2(double cutoff_hz, double damping_ratio, double sample_period_s);

/// The 2nd-order low-pass on six axes. Real-time safe.
class LowPass2 {
 public:
  explicit LowPass2(const LowPassCoefficients& c) : c_(c) { Reset(Wrench::Zero()); }
  /// Sets the state to the steady state for a constant input x (output x).
  void Reset(const Wrench& x);
  const Wrench& Step(const Wrench& x);
  const Wrench& Output() const { return y_; }
  const LowPassCoefficients& coefficients() const { return c_; }

 private:
  LowPassCoefficients c_;
  Wrench s1_, s2_, y_;
};

struct ConditionerParams {
  double sample_period_s = 1e-3;        ///< nominal sensor period (1 / force_sensor.rate_hz) [s]
  double filter_cutoff_hz = 15.0;       ///< natural frequency of the low-pass [Hz], < Nyquist
  double filter_damping_ratio = 0.7071; ///< zeta, in [0.1, 2]
  double tare_window_s = 0.2;           ///< >= one sample
  double stale_timeout_s = 0.01;        ///< > 0
  double saturation_force_n = 12.0;     ///< the sensor's per-axis range [N], > 0
  double saturation_torque_nm = 0.12;   ///< [N m], > 0
  double stuck_window_s = 0.02;         ///< 0: no stuck check; else >= 2 samples
  double spike_rate_n_per_s = 1000.0;   ///< fastest physical change of a force axis [N/s], > 0
  double spike_margin_n = 0.3;          ///< allowance for noise on a jump [N], >= 0
  double contact_threshold_n = 0.1;     ///< filtered tared f_z above this: in contact [N], >= 0
};

/// Throws std::invalid_argument "force conditioner: <field> = <value>, expected <...>".
void ValidateConditionerParams(const ConditionerParams& p);

/// One report of the conditioner.
struct ConditionedWrench {
  Wrench wrench = Wrench::Zero();  ///< filtered minus bias, in S [N, N m]
  Wrench bias = Wrench::Zero();    ///< current tare estimate (0 before the first tare)
  uint32_t health_flags = 0;       ///< health:: bits
  bool healthy = false;
  bool in_contact = false;
  bool tared = false;              ///< a tare has completed
  bool taring = false;             ///< a tare window is being collected
  uint32_t samples = 0;            ///< readings pushed since the previous Report (held ones included)
  int64_t last_sample_ns = 0;      ///< time of the newest reading (0: none yet)
};

class Conditioner {
 public:
  /// Consecutive spike readings held as outliers before a jump is accepted as a change of level.
  static constexpr int kMaxSpikeRun = 2;

  explicit Conditioner(const ConditionerParams& params);

  /// One reading taken at t_ns (increasing). Real-time safe.
  void Push(const Wrench& reading, int64_t t_ns);
  /// Starts a new tare window (the current bias stays in use until it completes). Real-time safe.
  void RequestTare();
  /// The conditioned wrench at now_ns (>= the last reading's time); clears the per-report event flags.
  ConditionedWrench Report(int64_t now_ns);

  const ConditionerParams& params() const { return params_; }
  const LowPass2& filter() const { return filter_; }
  int tare_window_samples() const { return tare_samples_; }
  int stuck_window_samples() const { return stuck_samples_; }
  uint64_t non_finite_readings() const { return non_finite_; }
  uint64_t spike_readings() const { return spikes_; }
  uint64_t tares_completed() const { return tares_; }

 private:
  void Accept(const Wrench& x);

  ConditionerParams params_;
  LowPass2 filter_;
  int tare_samples_ = 1;
  int stuck_samples_ = 0;
  int64_t stale_ns_ = 0;

  bool have_reading_ = false;   // any reading (finite or not)
  int64_t last_reading_ns_ = 0;
  bool have_accepted_ = false;  // a reading has entered the filter
  Wrench last_accepted_ = Wrench::Zero();
  int64_t last_accepted_ns_ = 0;
  int spike_run_ = 0;
  bool have_finite_ = false;
  Wrench last_finite_ = Wrench::Zero();
  int equal_run_ = 0;           // consecutive finite readings whose force axes equal the previous one

  Wrench bias_ = Wrench::Zero();
  bool tared_ = false;
  bool taring_ = true;
  Wrench tare_sum_ = Wrench::Zero();
  int tare_count_ = 0;
  bool in_contact_ = false;

  uint32_t events_ = 0;
  uint32_t samples_ = 0;
  uint64_t non_finite_ = 0;
  uint64_t spikes_ = 0;
  uint64_t tares_ = 0;
};

}  // namespace hfv::force
