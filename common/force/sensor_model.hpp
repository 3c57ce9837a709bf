// The F/T sensor model of hfv-force: turns the true contact wrench that hfv-sim publishes (PSM1/raw_cf, one
// sample per physics step) into the readings a wrist F/T sensor at the tip would give.
//
// Frame and sign (docs/METHOD.md §Frames): the wrench the tool exerts on the skin, in the sensor frame S at the tip
// (z along the tool axis, out of the tip), ordered (fx, fy, fz [N], tx, ty, tz [N m]); pushing gives f_z > 0. The
// sensor sits at the tip (S = T), so no frame transform is applied.
//
// Per sensor sample, per axis i: reading_i = clip(q * round((true_i + bias_i + n_i) / q), -sat, +sat), with
// n_i ~ N(0, sigma^2) from a seeded generator (mt19937_64 and Box-Muller written out here, so that the same seed
// and the same input give the same readings on any standard library), q the quantisation step (0: none) and
// sat the per-axis saturation (force axes and torque axes have their own sigma, q and sat). Quantising before
// clipping keeps a saturated reading exactly at +-sat. A non-finite true value is passed through unchanged
// (a real sensor cannot produce one, only a broken upstream; the conditioner flags it).
//
// Rate: the true samples come at the physics rate; the sensor samples at rate_hz <= that rate. A sensor sample
// is the true sample nearest to the sensor's sampling instant (decimation by sample-and-hold, no anti-alias
// averaging; with a ratio that is not an integer the sensor's sampling instants are quantised to physics steps,
// a jitter of up to half a physics step). At equal rates every true sample gives one reading. After a gap in
// the input the sensor's clock restarts at the next sample rather than bursting.
//
// Real-time safety: the constructor validates (std::invalid_argument naming the field) and may allocate;
// Step() allocates nothing and never throws.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <random>

namespace hfv::force {

/// (fx, fy, fz [N], tx, ty, tz [N m]) in S.
using Wrench = Eigen::Matrix<double, 6, 1>;

struct SensorModelParams {
  double rate_hz = 1000.0;                 ///< sensor sampling rate, <= 1 / input_period_s
  double input_period_s = 1e-3;            ///< period of the true samples (sim.physics_step_s)
  Wrench bias = Wrench::Zero();            ///< added offset [N, N m], |bias_i| <= 10
  double noise_sigma_force_n = 0.0;        ///< Gaussian noise per force axis [N]
  double noise_sigma_torque_nm = 0.0;      ///< per torque axis [N m]
  double saturation_force_n = 12.0;        ///< |f_i| clipped to this [N], > 0
  double saturation_torque_nm = 0.12;      ///< [N m], > 0
  double quantisation_force_n = 0.0;       ///< step [N], 0: none
  double quantisation_torque_nm = 0.0;     ///< step [N m], 0: none
  uint64_t seed = 1;                       ///< noise generator seed
};

/// Throws std::invalid_argument "force sensor model: <field> = <value>, expected <...>".
void ValidateSensorModelParams(const SensorModelParams& p);

class SensorModel {
 public:
  explicit SensorModel(const SensorModelParams& params);

  /// Feeds one true sample taken at t_ns (nanoseconds, increasing). Returns true and writes *reading when the
  /// sensor samples at this step (always at equal rates). Real-time safe.
  bool Step(const Wrench& true_S, int64_t t_ns, Wrench* reading);

  /// Applies bias, noise, quantisation and saturation to one value (draws six normals). Real-time safe.
  Wrench Measure(const Wrench& true_S);

  const SensorModelParams& params() const { return params_; }
  int64_t sensor_period_ns() const { return period_ns_; }

 private:
  double Normal();

  SensorModelParams params_;
  int64_t period_ns_ = 0;
  int64_t half_input_ns_ = 0;
  std::mt19937_64 gen_;
  bool started_ = false;
  int64_t next_ns_ = 0;
  bool have_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace hfv::force
