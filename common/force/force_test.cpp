// Tests of the force chain: the low-pass against its analytic step and frequency response and its noise gain,
// the sensor model's determinism, quantisation, saturation and rate, the tare, every health flag raised by its
// fault and not by clean data, the contact flag, parameter errors, and no allocation on the hot path.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <complex>
#include <limits>
#include <cstdlib>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "config/system_config.hpp"
#include "force/conditioner.hpp"
#include "force/force_chain.hpp"
#include "model/force_params.hpp"
#include "force/sensor_model.hpp"

// Heap allocations of this test binary (alloc_counter.cpp replaces operator new), so that the hot path can be
// shown to make none.
extern std::atomic<long> g_allocations;

namespace {

using hfv::force::Conditioner;
using hfv::force::ConditionerParams;
using hfv::force::ConditionedWrench;
using hfv::force::ForceChain;
using hfv::force::LowPass2;
using hfv::force::SensorModel;
using hfv::force::SensorModelParams;
using hfv::force::Wrench;
namespace health = hfv::force::health;

constexpr double kPi = 3.14159265358979323846;
constexpr int64_t kMs = 1000000;  // ns

Wrench Fz(double fz) {
  Wrench w = Wrench::Zero();
  w[2] = fz;
  return w;
}

// Analytic unit-step response of wn^2 / (s^2 + 2 zeta wn s + wn^2).
double AnalyticStep(double t, double wn, double zeta) {
  if (t <= 0) return 0.0;
  if (std::abs(zeta - 1.0) < 1e-12) return 1.0 - std::exp(-wn * t) * (1.0 + wn * t);
  if (zeta < 1.0) {
    const double wd = wn * std::sqrt(1.0 - zeta * zeta);
    return 1.0 - std::exp(-zeta * wn * t) * (std::cos(wd * t) + zeta / std::sqrt(1.0 - zeta * zeta) * std::sin(wd * t));
  }
  const double r = std::sqrt(zeta * zeta - 1.0);
  const double p1 = -wn * (zeta - r), p2 = -wn * (zeta + r);
  return 1.0 + (p2 * std::exp(p1 * t) - p1 * std::exp(p2 * t)) / (p1 - p2);
}

// ----- low-pass ---------------------------------------------------------------------------------------------

class LowPassStep : public ::testing::TestWithParam<double> {};

// The bilinear transform integrates with the trapezoidal rule, which sees the sampled step u[n] = 1 (n >= 0) as
// rising linearly over [-T, 0]: its response follows the analytic step response of a step at -T/2. Against
// that, the error is O((wn T)^2); against the unshifted one it would be about T/2 times the largest slope.
TEST_P(LowPassStep, FollowsTheAnalyticStepResponse) {
  const double zeta = GetParam(), fc = 15.0, T = 1e-3, wn = 2 * kPi * fc;
  LowPass2 f(hfv::force::DesignLowPass2(fc, zeta, T));
  double max_err = 0.0, peak = 0.0;
  for (int n = 0; n < 1000; ++n) {
    const double y = f.Step(Fz(1.0))[2];
    max_err = std::max(max_err, std::abs(y - AnalyticStep((n + 0.5) * T, wn, zeta)));
    peak = std::max(peak, y);
  }
  EXPECT_LT(max_err, 2e-3) << "zeta " << zeta;
  EXPECT_NEAR(f.Output()[2], 1.0, 1e-6) << "unit DC gain";
  const double overshoot = zeta < 1.0 ? std::exp(-kPi * zeta / std::sqrt(1 - zeta * zeta)) : 0.0;
  EXPECT_NEAR(peak - 1.0, overshoot, 2e-3) << "zeta " << zeta;
  std::printf("zeta %.4f: max |y - y_analytic(t + T/2)| = %.2e, overshoot %.4f (analytic %.4f)\n", zeta, max_err,
              peak - 1.0, overshoot);
}
INSTANTIATE_TEST_SUITE_P(Dampings, LowPassStep, ::testing::Values(0.5, 0.7071, 1.0, 1.5));

// Amplitude of the steady-state response to a sine at f, fitted over whole periods after the transient.
double MeasuredGain(const hfv::force::LowPassCoefficients& c, double f, double T) {
  LowPass2 lp(c);
  const int settle = static_cast<int>(20.0 / (f * T)) + 2000;
  const int n_fit = static_cast<int>(std::round(50.0 / (f * T)));
  double sc = 0, ss = 0, cc = 0, sn = 0, cs = 0;
  for (int n = 0; n < settle + n_fit; ++n) {
    const double ph = 2 * kPi * f * n * T;
    const double y = lp.Step(Fz(std::sin(ph)))[2];
    if (n < settle) continue;
    sn += y * std::sin(ph);
    cs += y * std::cos(ph);
    ss += std::sin(ph) * std::sin(ph);
    cc += std::cos(ph) * std::cos(ph);
    sc += std::sin(ph) * std::cos(ph);
  }
  const double det = ss * cc - sc * sc;
  const double a = (sn * cc - cs * sc) / det, b = (cs * ss - sn * sc) / det;
  return std::hypot(a, b);
}

// With prewarping, the digital gain at the cut-off equals the analogue |H(j wn)| = 1 / (2 zeta): -3 dB for
// Butterworth. The 200 Hz case (wn T = 1.26) is where an unwarped bilinear map would miss it.
TEST(LowPass, GainAtTheCutoffIsTheAnalogueOneEvenNearNyquist) {
  const double T = 1e-3;
  for (double fc : {15.0, 200.0}) {
    for (double zeta : {0.5, 0.7071, 1.0}) {
      const auto c = hfv::force::DesignLowPass2(fc, zeta, T);
      const double g = MeasuredGain(c, fc, T);
      EXPECT_NEAR(g, 1.0 / (2 * zeta), 2e-3) << "fc " << fc << " zeta " << zeta;
      EXPECT_NEAR((c.b0 + c.b1 + c.b2) / (1 + c.a1 + c.a2), 1.0, 1e-12);
      if (zeta == 0.7071) std::printf("fc %.0f Hz: gain at cut-off %.5f = %.3f dB\n", fc, g, 20 * std::log10(g));
    }
  }
  // Well above the cut-off the 2nd-order roll-off: at 10 fc the analogue gain is ~1/99; the bilinear map adds
  // attenuation towards Nyquist, never less.
  const auto c = hfv::force::DesignLowPass2(15.0, 0.7071, T);
  EXPECT_LT(MeasuredGain(c, 150.0, T), 1.0 / 99.0 * 1.01);
}

// White noise of sigma through the filter: sigma * sqrt(sum h^2), and for wn T << 1 the analogue value
// sigma * sqrt(wn T / (4 zeta)) (0.183 for 15 Hz, zeta 0.7071, 1 kHz: 0.03 N becomes 0.0055 N).
TEST(LowPass, AttenuatesWhiteNoiseByItsDesignedFactor) {
  const double T = 1e-3, fc = 15.0, zeta = 0.7071, wn = 2 * kPi * fc;
  const auto c = hfv::force::DesignLowPass2(fc, zeta, T);
  LowPass2 impulse(c);
  double h2 = impulse.Step(Fz(1.0))[2] * impulse.Output()[2];
  for (int n = 1; n < 20000; ++n) h2 += std::pow(impulse.Step(Fz(0.0))[2], 2);
  const double designed = std::sqrt(h2), analogue = std::sqrt(wn * T / (4 * zeta));
  EXPECT_NEAR(designed, analogue, 0.02 * analogue);

  SensorModelParams mp;
  mp.noise_sigma_force_n = 0.03;
  mp.seed = 7;
  SensorModel noise(mp);
  LowPass2 f(c);
  const int n = 400000;
  double in2 = 0, out2 = 0;
  for (int i = 0; i < n; ++i) {
    const Wrench x = noise.Measure(Wrench::Zero());
    const double y = f.Step(x)[2];
    if (i < 1000) continue;
    in2 += x[2] * x[2];
    out2 += y * y;
  }
  const double measured = std::sqrt(out2 / in2);
  EXPECT_NEAR(measured, designed, 0.02 * designed);
  std::printf("noise gain: measured %.4f, sqrt(sum h^2) %.4f, analogue %.4f\n", measured, designed, analogue);
}

TEST(LowPass, RejectsACutoffAtOrAboveNyquist) {
  EXPECT_THROW(hfv::force::DesignLowPass2(500.0, 0.7, 1e-3), std::invalid_argument);
  try {
    hfv::force::DesignLowPass2(15.0, 0.0, 1e-3);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("filter_damping_ratio"), std::string::npos) << e.what();
  }
}

// ----- sensor model -----------------------------------------------------------------------------------------

SensorModelParams NoisyModel(uint64_t seed) {
  SensorModelParams p;
  p.bias << 0.05, -0.03, 0.1, 0.001, -0.0008, 0.0005;
  p.noise_sigma_force_n = 0.03;
  p.noise_sigma_torque_nm = 0.0005;
  p.quantisation_force_n = 0.003125;
  p.quantisation_torque_nm = 1.5625e-5;
  p.seed = seed;
  return p;
}

TEST(SensorModel, SameSeedAndInputGiveTheSameReadingsAnotherSeedOthers) {
  SensorModel a(NoisyModel(42)), b(NoisyModel(42)), c(NoisyModel(43));
  int differ = 0;
  for (int i = 0; i < 5000; ++i) {
    const Wrench t = Fz(0.5 * std::sin(i * 1e-2));
    Wrench ra, rb, rc;
    ASSERT_TRUE(a.Step(t, i * kMs, &ra));
    ASSERT_TRUE(b.Step(t, i * kMs, &rb));
    ASSERT_TRUE(c.Step(t, i * kMs, &rc));
    ASSERT_EQ(ra, rb) << "sample " << i;
    if (ra != rc) ++differ;
  }
  EXPECT_GT(differ, 4900);
}

TEST(SensorModel, NoiseHasTheConfiguredMeanAndSigma) {
  SensorModelParams p = NoisyModel(3);
  SensorModel m(p);
  const int n = 100000;
  Wrench sum = Wrench::Zero(), sum2 = Wrench::Zero();
  for (int i = 0; i < n; ++i) {
    const Wrench r = m.Measure(Wrench::Zero());
    sum += r;
    sum2 += r.cwiseProduct(r);
  }
  for (int i = 0; i < 6; ++i) {
    const double q = i < 3 ? p.quantisation_force_n : p.quantisation_torque_nm;
    const double sigma = std::sqrt(std::pow(i < 3 ? p.noise_sigma_force_n : p.noise_sigma_torque_nm, 2) + q * q / 12);
    const double mean = sum[i] / n, sd = std::sqrt(sum2[i] / n - mean * mean);
    EXPECT_NEAR(mean, p.bias[i], 4 * sigma / std::sqrt(n)) << "axis " << i;
    EXPECT_NEAR(sd, sigma, 0.02 * sigma) << "axis " << i;
  }
}

TEST(SensorModel, QuantisationAndSaturationAreExact) {
  SensorModelParams p;
  p.bias << 0.01, 0, 0, 0, 0, 0;
  p.quantisation_force_n = 0.003125;
  p.quantisation_torque_nm = 1.5625e-5;
  p.saturation_force_n = 12.0;
  p.saturation_torque_nm = 0.12;
  SensorModel m(p);
  for (double x : {0.0, 0.0012, 0.0016, -0.0016, 0.4321, -3.3, 11.99}) {
    Wrench t = Wrench::Constant(x * 0.01);
    t.head<3>().setConstant(x);
    const Wrench r = m.Measure(t);
    for (int i = 0; i < 6; ++i) {
      const double q = i < 3 ? p.quantisation_force_n : p.quantisation_torque_nm;
      EXPECT_EQ(r[i], q * std::round((t[i] + p.bias[i]) / q)) << "x " << x << " axis " << i;
      EXPECT_LE(std::abs(r[i] - (t[i] + p.bias[i])), q / 2 + 1e-15);
    }
  }
  Wrench big;
  big << 100, -100, 12.5, 5, -5, 0.1205;
  const Wrench r = m.Measure(big);
  EXPECT_EQ(r[0], 12.0);
  EXPECT_EQ(r[1], -12.0);
  EXPECT_EQ(r[2], 12.0);
  EXPECT_EQ(r[3], 0.12);
  EXPECT_EQ(r[4], -0.12);
  EXPECT_EQ(r[5], 0.12);
  Wrench bad = Wrench::Zero();
  bad[1] = std::nan("");
  bad[4] = INFINITY;
  const Wrench rb = m.Measure(bad);
  EXPECT_TRUE(std::isnan(rb[1]));
  EXPECT_TRUE(std::isinf(rb[4])) << "a non-finite true value is passed through, not clipped into range";
  EXPECT_TRUE(std::isfinite(rb[0]));
}

TEST(SensorModel, RateDecimatesByHoldWithoutBursts) {
  SensorModelParams p;
  p.rate_hz = 250.0;
  SensorModel m(p);
  std::vector<int> taken;
  Wrench r;
  for (int i = 0; i < 1000; ++i) {
    if (m.Step(Fz(i * 1e-3), i * kMs, &r)) {
      taken.push_back(i);
      EXPECT_EQ(r[2], i * 1e-3) << "a reading is the true sample of its step";
    }
  }
  ASSERT_EQ(taken.size(), 250u);
  for (size_t k = 0; k < taken.size(); ++k) EXPECT_EQ(taken[k], static_cast<int>(4 * k));

  p.rate_hz = 300.0;
  SensorModel m3(p);
  int count = 0, last = -1;
  for (int i = 0; i < 3000; ++i) {
    if (!m3.Step(Fz(0), i * kMs, &r)) continue;
    if (last >= 0) {
      EXPECT_TRUE(i - last == 3 || i - last == 4) << "interval " << i - last;
    }
    last = i;
    ++count;
  }
  EXPECT_NEAR(count, 900, 1);

  // A gap of 50 ms: one reading at the next sample, then the normal rate again.
  SensorModel mg(p);
  int after_gap = 0;
  for (int i = 0; i < 10; ++i) mg.Step(Fz(0), i * kMs, &r);
  for (int i = 60; i < 64; ++i) after_gap += mg.Step(Fz(0), i * kMs, &r) ? 1 : 0;
  EXPECT_EQ(after_gap, 2);  // at 60 and 63 (or 64): never one per physics step

  p.rate_hz = 2000.0;
  try {
    SensorModel too_fast(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rate_hz"), std::string::npos) << e.what();
  }
}

// ----- conditioner ------------------------------------------------------------------------------------------

ConditionerParams CleanParams() {
  ConditionerParams c;  // library defaults: 1 kHz, 15 Hz Butterworth, 200 ms tare, 10 ms stale
  c.stuck_window_s = 0.02;
  c.spike_margin_n = 0.3;
  return c;
}

// Readings of a noisy sensor (default config) for a true f_z profile: one per ms from t0.
struct Feed {
  SensorModel model{NoisyModel(11)};
  int64_t t_ns = 0;
  void Run(Conditioner& c, int n, double fz) {
    for (int i = 0; i < n; ++i, t_ns += kMs) c.Push(model.Measure(Fz(fz)), t_ns);
  }
};

TEST(Conditioner, BeforeAnyReadingItIsStaleAndNotTared) {
  Conditioner c(CleanParams());
  const ConditionedWrench r = c.Report(0);
  EXPECT_EQ(r.health_flags, health::kStale | health::kNotTared);
  EXPECT_FALSE(r.healthy);
  EXPECT_TRUE(r.wrench.allFinite());
}

TEST(Conditioner, TareRemovesTheBiasToWithinNoiseOverSqrtN) {
  for (double scale : {1.0, 20.0}) {  // the default bias, and one of 2 N on f_z (1 % of it: 0.02 N)
    Conditioner c(CleanParams());
    Feed feed;
    feed.model = SensorModel([&] {
      SensorModelParams p = NoisyModel(11);
      p.bias *= scale;
      return p;
    }());
    const int n = c.tare_window_samples();
    ASSERT_EQ(n, 200);
    feed.Run(c, n - 1, 0.0);
    ConditionedWrench r = c.Report(feed.t_ns - kMs);
    EXPECT_TRUE(r.health_flags & health::kNotTared) << "one reading short of the window";
    feed.Run(c, 1, 0.0);
    r = c.Report(feed.t_ns - kMs);
    EXPECT_FALSE(r.health_flags & health::kNotTared);
    EXPECT_TRUE(r.tared);
    const Wrench bias = NoisyModel(11).bias * scale;
    for (int i = 0; i < 6; ++i) {
      const double sigma = i < 3 ? 0.03 : 0.0005;
      EXPECT_NEAR(r.bias[i], bias[i], 4 * sigma / std::sqrt(n)) << "axis " << i;
    }
    if (scale > 1) {
      EXPECT_NEAR(r.bias[2], bias[2], 0.01 * std::abs(bias[2]));
    }
    std::printf("bias %.3f N on f_z: tare error %.5f N (4 sigma/sqrt(N) = %.5f N)\n", bias[2], r.bias[2] - bias[2],
                4 * 0.03 / std::sqrt(n));
    // The tared, filtered output then averages to zero.
    double mean = 0;
    for (int k = 0; k < 500; ++k) {
      feed.Run(c, 1, 0.0);
      mean += c.Report(feed.t_ns - kMs).wrench[2] / 500;
    }
    EXPECT_NEAR(mean, 0.0, 0.01);
  }
}

TEST(Conditioner, ReTareOnRequestWaitsUntilOutOfContact) {
  Conditioner c(CleanParams());
  Feed feed;
  feed.Run(c, 300, 0.0);
  const Wrench first_bias = c.Report(feed.t_ns).bias;
  // Press (0.5 N > threshold 0.1 N) and ask for a tare: it must not take the contact force as bias.
  feed.Run(c, 100, 0.5);
  c.RequestTare();
  feed.Run(c, 400, 0.5);
  ConditionedWrench r = c.Report(feed.t_ns - kMs);
  EXPECT_TRUE(r.in_contact);
  EXPECT_TRUE(r.taring);
  EXPECT_EQ(r.bias, first_bias) << "the old bias stays in use while the re-tare waits";
  EXPECT_NEAR(r.wrench[2], 0.5, 0.03);
  // Release: the bias drifted by +0.06 N meanwhile (below the 0.1 N threshold: out of contact); the re-tare
  // completes after a whole free window.
  feed.Run(c, 100, 0.06);
  EXPECT_TRUE(c.Report(feed.t_ns - kMs).taring);
  feed.Run(c, 200, 0.06);
  r = c.Report(feed.t_ns - kMs);
  EXPECT_FALSE(r.taring);
  EXPECT_EQ(c.tares_completed(), 2u);
  EXPECT_NEAR(r.bias[2], first_bias[2] + 0.06, 0.01);
  EXPECT_NEAR(r.wrench[2], 0.0, 0.03);
}

TEST(Conditioner, CleanNoisyDataRaisesNoFlag) {
  Conditioner c(CleanParams());
  Feed feed;
  feed.Run(c, 200, 0.0);
  (void)c.Report(feed.t_ns - kMs);
  uint32_t seen = 0;
  // 10 s of 33-sample ticks: free, a slow press to 2 N at 1 N/s, hold, release.
  for (int tick = 0; tick < 300; ++tick) {
    for (int i = 0; i < 33; ++i) {
      const double t = (tick * 33 + i) * 1e-3;
      const double fz = t < 2 ? 0.0 : t < 4 ? (t - 2) : t < 8 ? 2.0 : std::max(0.0, 2.0 - (t - 8) * 2);
      feed.Run(c, 1, fz);
    }
    seen |= c.Report(feed.t_ns - kMs).health_flags;
  }
  EXPECT_EQ(seen, 0u);
  EXPECT_EQ(c.spike_readings(), 0u);
}

TEST(Conditioner, NaNAndInfAreFlaggedAndNeverEnterTheFilter) {
  const double inf = std::numeric_limits<double>::infinity();
  for (double bad : {std::nan(""), inf, -inf}) {
    Conditioner c(CleanParams()), ref(CleanParams());
    Feed feed;
    SensorModel same = feed.model;
    for (int i = 0; i < 300; ++i) {
      const Wrench x = feed.model.Measure(Fz(0.3));
      const Wrench y = same.Measure(Fz(0.3));
      c.Push(x, i * kMs);
      ref.Push(y, i * kMs);
    }
    (void)c.Report(299 * kMs);
    (void)ref.Report(299 * kMs);
    Wrench last = same.Measure(Fz(0.3));
    (void)feed.model.Measure(Fz(0.3));
    c.Push(last, 300 * kMs);
    ref.Push(last, 300 * kMs);
    Wrench poisoned = feed.model.Measure(Fz(0.3));
    (void)same.Measure(Fz(0.3));
    poisoned[2] = bad;
    c.Push(poisoned, 301 * kMs);
    ref.Push(last, 301 * kMs);  // the reference holds the previous reading instead
    const ConditionedWrench r = c.Report(301 * kMs), rr = ref.Report(301 * kMs);
    EXPECT_EQ(r.health_flags, health::kNaN) << "bad " << bad;
    EXPECT_FALSE(r.healthy);
    EXPECT_TRUE(r.wrench.allFinite());
    EXPECT_EQ(r.wrench, rr.wrench);
    EXPECT_EQ(c.non_finite_readings(), 1u);
    for (int i = 302; i < 400; ++i) c.Push(feed.model.Measure(Fz(0.3)), i * kMs);
    EXPECT_EQ(c.Report(399 * kMs).health_flags, 0u) << "cleared once clean readings follow";
  }
}

TEST(Conditioner, StuckIsFlaggedAfterItsWindowOnly) {
  Conditioner c(CleanParams());
  Feed feed;
  feed.Run(c, 300, 0.0);
  (void)c.Report(feed.t_ns - kMs);
  const Wrench frozen = feed.model.Measure(Fz(0.0));
  const int n = c.stuck_window_samples();
  ASSERT_EQ(n, 20);
  for (int i = 0; i < n - 1; ++i, feed.t_ns += kMs) c.Push(frozen, feed.t_ns);
  EXPECT_EQ(c.Report(feed.t_ns - kMs).health_flags, 0u) << n - 1 << " equal readings";
  c.Push(frozen, feed.t_ns);
  feed.t_ns += kMs;
  EXPECT_EQ(c.Report(feed.t_ns - kMs).health_flags, health::kStuck);
  feed.Run(c, 1, 0.0);
  EXPECT_EQ(c.Report(feed.t_ns - kMs).health_flags, 0u);
}

TEST(Conditioner, SpikeIsFlaggedAndHeldALevelChangeIsAccepted) {
  Conditioner c(CleanParams()), ref(CleanParams());
  Feed feed;
  SensorModel same = feed.model;
  for (int i = 0; i < 300; ++i) {
    c.Push(feed.model.Measure(Fz(0.0)), i * kMs);
    ref.Push(same.Measure(Fz(0.0)), i * kMs);
  }
  (void)c.Report(299 * kMs);
  (void)ref.Report(299 * kMs);
  const Wrench before = same.Measure(Fz(0.0));
  (void)feed.model.Measure(Fz(0.0));
  c.Push(before, 300 * kMs);
  ref.Push(before, 300 * kMs);
  Wrench spike = feed.model.Measure(Fz(0.0));
  (void)same.Measure(Fz(0.0));
  spike[0] += 5.0;  // 5 N in 1 ms on f_x: 5000 N/s
  c.Push(spike, 301 * kMs);
  ref.Push(before, 301 * kMs);
  ConditionedWrench r = c.Report(301 * kMs);
  EXPECT_EQ(r.health_flags, health::kSpike);
  EXPECT_EQ(r.wrench, ref.Report(301 * kMs).wrench) << "the spike is held out of the filter";
  int64_t t = 302 * kMs;
  for (int i = 0; i < 50; ++i, t += kMs) c.Push(feed.model.Measure(Fz(0.0)), t);
  EXPECT_EQ(c.Report(t - kMs).health_flags, 0u);

  // A real step of 5 N: flagged, held for kMaxSpikeRun readings (the allowance grows with the time since the
  // last accepted reading: 1.3, 2.3, 3.3 N), then followed.
  for (int i = 0; i < 200; ++i, t += kMs) c.Push(feed.model.Measure(Fz(5.0)), t);
  r = c.Report(t - kMs);
  EXPECT_TRUE(r.health_flags & health::kSpike);
  EXPECT_NEAR(r.wrench[2], 5.0, 0.03);
  EXPECT_EQ(c.spike_readings(), 1u + Conditioner::kMaxSpikeRun + 1u);
  for (int i = 0; i < 10; ++i, t += kMs) c.Push(feed.model.Measure(Fz(5.0)), t);
  EXPECT_EQ(c.Report(t - kMs).health_flags, 0u);
}

TEST(Conditioner, SaturationIsFlaggedAtTheRangeOnly) {
  ConditionerParams p = CleanParams();
  Conditioner c(p);
  Feed feed;
  feed.Run(c, 300, 0.0);
  (void)c.Report(feed.t_ns - kMs);
  SensorModelParams mp = NoisyModel(5);
  SensorModel m(mp);
  // Ramp the true f_z slowly up to 11.5 N (below 12 N - the noise), then to 14 N.
  for (int i = 0; i < 11500; ++i, feed.t_ns += kMs) c.Push(m.Measure(Fz(i * 1e-3)), feed.t_ns);
  EXPECT_FALSE(c.Report(feed.t_ns - kMs).health_flags & health::kSaturated);
  for (int i = 0; i < 2500; ++i, feed.t_ns += kMs) c.Push(m.Measure(Fz(11.5 + i * 1e-3)), feed.t_ns);
  ConditionedWrench r = c.Report(feed.t_ns - kMs);
  EXPECT_TRUE(r.health_flags & health::kSaturated);
  EXPECT_NEAR(r.wrench[2] + r.bias[2], 12.0, 1e-6) << "the filter settles at the clipped value";
  Wrench torque = Wrench::Zero();
  torque[4] = -p.saturation_torque_nm;
  c.Push(torque, feed.t_ns);
  EXPECT_TRUE(c.Report(feed.t_ns).health_flags & health::kSaturated);
}

TEST(Conditioner, StaleAfterTimeoutAndOnAGap) {
  Conditioner c(CleanParams());
  Feed feed;
  feed.Run(c, 300, 0.0);
  const int64_t last = feed.t_ns - kMs;
  EXPECT_EQ(c.Report(last + 10 * kMs).health_flags, 0u) << "exactly the timeout is not stale yet";
  ConditionedWrench r = c.Report(last + 11 * kMs);
  EXPECT_EQ(r.health_flags, health::kStale);
  EXPECT_TRUE(r.wrench.allFinite());
  // A gap of 20 ms between readings: stale in the report that contains the gap, not in the next.
  feed.t_ns += 20 * kMs;
  feed.Run(c, 33, 0.0);
  EXPECT_EQ(c.Report(feed.t_ns - kMs).health_flags, health::kStale);
  feed.Run(c, 33, 0.0);
  EXPECT_EQ(c.Report(feed.t_ns - kMs).health_flags, 0u);
}

TEST(Conditioner, ContactFlagFollowsTheFilteredForceAgainstTheThreshold) {
  Conditioner c(CleanParams());  // threshold 0.1 N
  Feed feed;
  feed.Run(c, 300, 0.0);
  EXPECT_FALSE(c.Report(feed.t_ns - kMs).in_contact);
  feed.Run(c, 300, 0.05);
  EXPECT_FALSE(c.Report(feed.t_ns - kMs).in_contact);
  // A step to 0.5 N: contact once the filtered force crosses 0.1 N, a few ms (0.11 of the 0.45 N step: ~5 ms at 15 Hz).
  int first = -1;
  for (int i = 0; i < 100 && first < 0; ++i) {
    feed.Run(c, 1, 0.5);
    if (c.Report(feed.t_ns - kMs).in_contact) first = i;
  }
  EXPECT_GE(first, 4);
  EXPECT_LE(first, 20);
  feed.Run(c, 300, 0.0);
  EXPECT_FALSE(c.Report(feed.t_ns - kMs).in_contact);
}

TEST(Conditioner, BadParametersNameTheField) {
  auto expect_field = [](ConditionerParams p, const std::string& field) {
    try {
      Conditioner c(p);
      ADD_FAILURE() << "accepted bad " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  ConditionerParams p = CleanParams();
  p.filter_cutoff_hz = 600;
  expect_field(p, "filter_cutoff_hz");
  p = CleanParams();
  p.stale_timeout_s = 0;
  expect_field(p, "stale_timeout_s");
  p = CleanParams();
  p.tare_window_s = 1e-4;
  expect_field(p, "tare_window_s");
  p = CleanParams();
  p.stuck_window_s = 1e-3;
  expect_field(p, "stuck_window_s");
  p = CleanParams();
  p.contact_threshold_n = std::nan("");
  expect_field(p, "contact_threshold_n");
}

// ----- the chain from the config ----------------------------------------------------------------------------

TEST(ForceChain, ParametersFromTheDefaultConfig) {
  const auto s = hfv::config::LoadSystemConfig("configs/default.pbtxt");
  const auto p = hfv::model::MakeForceChainParams(s);
  EXPECT_EQ(p.sensor.rate_hz, s.force_sensor().rate_hz());
  EXPECT_EQ(p.sensor.bias[2], s.force_sensor().bias(2));
  EXPECT_EQ(p.sensor.seed, hfv::force::ForceNoiseSeed(s.sim().random_seed()));
  EXPECT_NE(p.sensor.seed, s.sim().random_seed());
  EXPECT_DOUBLE_EQ(p.conditioner.contact_threshold_n,
                   std::max(s.controller().contact_threshold_fraction() * s.task().f_d_n(),
                            s.controller().contact_threshold_min_n()));
  EXPECT_GT(p.conditioner.stuck_window_s, 0.0) << "noise 0.03 N > quantisation 0.003 N: stuck check on";

  hfv::config::System bad = s;
  bad.mutable_force_sensor()->set_filter_cutoff_hz(600);
  try {
    (void)hfv::model::MakeForceChainParams(bad);
    FAIL();
  } catch (const hfv::config::ConfigError& e) {
    ASSERT_EQ(e.Issues().size(), 1u);
    EXPECT_EQ(e.Issues()[0].field_path, "force_sensor.filter_cutoff_hz") << e.what();
  }
}

// The report-parity profile (f_d = 0) builds too: the contact threshold falls back to contact_threshold_min_n.
TEST(ForceChain, ParametersFromTheParityConfig) {
  const auto s = hfv::config::LoadSystemConfig("configs/parity.pbtxt");
  const auto p = hfv::model::MakeForceChainParams(s);
  EXPECT_DOUBLE_EQ(p.conditioner.contact_threshold_n,
                   std::max(s.controller().contact_threshold_fraction() * s.task().f_d_n(),
                            s.controller().contact_threshold_min_n()));
  EXPECT_GT(p.conditioner.contact_threshold_n, 0.0);
  ForceChain chain(p);
  EXPECT_EQ(chain.conditioner().tare_window_samples(), 200);
}

// The per-sample path allocates nothing (operator new is counted above).
TEST(ForceChain, HotPathDoesNotAllocate) {
  const auto s = hfv::config::LoadSystemConfig("configs/default.pbtxt");
  ForceChain chain(hfv::model::MakeForceChainParams(s));
  const long before = g_allocations.load();
  uint32_t flags = 0;
  for (int tick = 0; tick < 100; ++tick) {
    for (int i = 0; i < 33; ++i) {
      Wrench w = Fz(tick > 50 ? 0.5 : 0.0);
      if (tick == 70 && i == 3) w[1] = std::nan("");
      chain.PushTrue(w, (tick * 33 + i) * kMs);
    }
    if (tick == 80) chain.RequestTare();
    flags |= chain.Report((tick * 33 + 32) * kMs).health_flags;
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_TRUE(flags & health::kNaN);
}

// Injected sensor faults (force_sensor.inject_fault): each kind changes exactly the readings of its window, and
// the conditioner flags it.
TEST(SensorFaultInjector, EachKindChangesOnlyItsWindowAndIsFlagged) {
  using hfv::force::SensorFaultKind;
  using hfv::force::SensorFaultWindow;
  const struct {
    SensorFaultKind kind;
    uint32_t flag;
  } cases[] = {{SensorFaultKind::kNaN, health::kNaN},
               {SensorFaultKind::kStuck, health::kStuck},
               {SensorFaultKind::kSpike, health::kSpike},
               {SensorFaultKind::kSaturate, health::kSaturated}};
  const auto s = hfv::config::LoadSystemConfig("configs/default.pbtxt");
  for (const auto& c : cases) {
    auto p = hfv::model::MakeForceChainParams(s);
    SensorFaultWindow w;
    w.kind = c.kind;
    w.start_ns = 500 * kMs;
    w.end_ns = 600 * kMs;
    w.spike_n = 2.0;
    w.saturation_n = s.force_sensor().saturation_force_n();
    p.faults = {w};
    ForceChain chain(p);
    uint32_t before = 0, during = 0, after = 0;
    for (int ms = 0; ms < 1000; ++ms) {
      chain.PushTrue(Fz(0.0), ms * kMs);
      if (ms % 33 == 32) {
        const uint32_t f = chain.Report(ms * kMs).health_flags;
        // The window [500, 600) ms and one report period after it (stuck / spike look back at the last readings).
        (ms < 500 ? before : ms < 640 ? during : after) |= f;
      }
    }
    EXPECT_EQ(before & c.flag, 0u) << static_cast<int>(c.kind);
    EXPECT_NE(during & c.flag, 0u) << static_cast<int>(c.kind);
    EXPECT_EQ(after, 0u) << static_cast<int>(c.kind) << ": still unhealthy after the window";
    EXPECT_EQ(chain.faults().faulted_readings(), 100u) << static_cast<int>(c.kind);
  }
}

TEST(SensorFaultInjector, RejectsAnEmptyWindowAndAZeroSpike) {
  using hfv::force::SensorFaultKind;
  hfv::force::SensorFaultWindow w;
  w.start_ns = w.end_ns = 10;
  EXPECT_THROW(hfv::force::SensorFaultInjector({w}), std::invalid_argument);
  w.end_ns = 20;
  w.kind = SensorFaultKind::kSpike;
  EXPECT_THROW(hfv::force::SensorFaultInjector({w}), std::invalid_argument);
}

}  // namespace
