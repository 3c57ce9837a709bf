// The MISSION §9 figures on synthetic records whose answers are known by construction.
#include <gtest/gtest.h>

#include <cmath>

#include "metrics/run_metrics.hpp"

namespace hfv::metrics {
namespace {

constexpr std::uint32_t kHome = 1, kServo = 3, kDwell = 4, kStitch = 5, kRetract = 6;

struct Builder {
  std::vector<TickSample> samples;
  std::uint64_t tick = 0;
  std::array<std::uint32_t, 8> status{};
  // Adds a tick of 33 samples given by f(j) (j = 0..32 within the tick).
  template <class F>
  TickSample& Add(std::uint32_t phase, int spot, F f) {
    TickSample t;
    t.tick = tick;
    t.sim_time_s = 0.033 * static_cast<double>(tick);
    ++tick;
    t.phase = phase;
    t.current_spot = spot;
    t.spot_status = status;
    for (int j = 0; j < 33; ++j) t.normal_force_n.push_back(f(j));
    t.tip_W = frames::Vec3(0.0, 0.0, 0.0);
    samples.push_back(t);
    return samples.back();
  }
};

RunInfo Info() {
  RunInfo info;
  info.f_d_n = 0.5;
  info.f_max_n = 3.0;
  info.spot_centres_W = {frames::Vec3(0.0, 0.0, 0.0)};
  return info;
}

// Home, servo with a ramp to f_d, a dwell around f_d, stitch, retract.
Builder OneSpot(double dwell_offset_n, double overshoot_n) {
  Builder b;
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  for (int k = 0; k < 20; ++k) b.Add(kServo, 0, [](int) { return 0.0; });  // free approach
  for (int k = 0; k < 10; ++k) {  // contact: ramp 0 -> f_d + overshoot over 330 samples
    b.Add(kServo, 0, [&, k](int j) { return (0.5 + overshoot_n) * (33.0 * k + j) / 330.0; });
  }
  for (int k = 0; k < 61; ++k) {
    auto& t = b.Add(kDwell, 0, [&](int j) { return 0.5 + dwell_offset_n * ((j % 2) ? 1.0 : -1.0); });
    t.servo_error_px = 0.2;
    t.tip_W = frames::Vec3(0.0003, 0.0004, -0.001);  // 0.5 mm from the spot centre in the skin plane
  }
  b.status[0] = 2;
  for (int k = 0; k < 5; ++k) b.Add(kStitch, 0, [](int) { return 0.5; });
  for (int k = 0; k < 10; ++k) b.Add(kRetract, 0, [k](int) { return k < 2 ? 0.3 : 0.0; });
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  return b;
}

TEST(Metrics, FiguresOfAGoodSpot) {
  Builder b = OneSpot(0.01, 0.05);
  const report::RunSummary r = ComputeSummary(Info(), b.samples);
  ASSERT_EQ(r.spots_size(), 1);
  const report::SpotSummary& s = r.spots(0);
  EXPECT_TRUE(s.sutured());
  EXPECT_EQ(s.attempts(), 1u);
  EXPECT_NEAR(s.mean_force_error_n(), 0.01, 1e-12);
  EXPECT_NEAR(s.peak_force_n(), 0.55 * 329.0 / 330.0, 1e-12);
  EXPECT_EQ(s.bounces(), 0u);
  EXPECT_NEAR(s.servo_error_px(), 0.2, 1e-12);
  EXPECT_NEAR(s.placement_error_mm(), 0.5, 1e-9);
  EXPECT_NEAR(s.axis_angle_deg(), 0.0, 1e-9);
  EXPECT_NEAR(s.dwell_s(), 61 * 0.033, 1e-9);
  // Contact: the first sample >= 0.05 N of the ramp 0.55 * i / 330 is i = 30, in tick 30 (k = 0 of the ramp).
  EXPECT_NEAR(s.time_to_contact_s(), (30 * 0.033 - 2 * 0.001) - 10 * 0.033, 1e-9);
  EXPECT_TRUE(s.meets_bar()) << s.DebugString();
  EXPECT_TRUE(r.all_met_bar());
}

TEST(Metrics, TheForceFiguresUseTheJudgedDwellWindow) {
  // The first 30 of the 61 dwell ticks are 0.1 N off, the last 31 exact: over a 1 s window only the exact
  // part counts (30 ticks = 0.99 s, the 31st would make 1.023 s > 1 s).
  Builder b = OneSpot(0.0, 0.05);
  int dwell_tick = 0;
  for (auto& t : b.samples) {
    if (t.phase != kDwell) continue;
    if (dwell_tick++ < 30) {
      for (double& f : t.normal_force_n) f = 0.6;
    }
  }
  RunInfo info = Info();
  EXPECT_NEAR(ComputeSummary(info, b.samples).spots(0).mean_force_error_n(), 0.1 * 30.0 / 61.0, 1e-12);
  info.dwell_window_s = 1.0;
  const auto s = ComputeSummary(info, b.samples).spots(0);
  EXPECT_NEAR(s.mean_force_error_n(), 0.0, 1e-12);
  EXPECT_NEAR(s.dwell_s(), 30 * 0.033, 1e-9);
}

TEST(Metrics, EachBoundFailsWhenCrossed) {
  {  // mean error 0.03 > 0.025
    Builder b = OneSpot(0.03, 0.05);
    const auto s = ComputeSummary(Info(), b.samples).spots(0);
    EXPECT_FALSE(s.meets_bar());
    ASSERT_EQ(s.failed_bounds_size(), 1);
    EXPECT_NE(s.failed_bounds(0).find("mean_force_error_n"), std::string::npos);
  }
  {  // peak 0.65 > 0.6
    Builder b = OneSpot(0.01, 0.16);
    const auto s = ComputeSummary(Info(), b.samples).spots(0);
    ASSERT_EQ(s.failed_bounds_size(), 1);
    EXPECT_NE(s.failed_bounds(0).find("peak_force_n"), std::string::npos);
  }
  {  // tilted 6 degrees at touchdown
    Builder b = OneSpot(0.01, 0.05);
    const double a = 6.0 * 3.14159265358979323846 / 180.0;
    for (auto& t : b.samples) t.tool_z_W = frames::Vec3(std::sin(a), 0.0, -std::cos(a));
    const auto s = ComputeSummary(Info(), b.samples).spots(0);
    EXPECT_NEAR(s.axis_angle_deg(), 6.0, 1e-9);
    ASSERT_EQ(s.failed_bounds_size(), 1);
    EXPECT_NE(s.failed_bounds(0).find("axis_angle_deg"), std::string::npos);
  }
  {  // never marked done
    Builder b = OneSpot(0.01, 0.05);
    for (auto& t : b.samples) t.spot_status[0] = 0;
    const auto s = ComputeSummary(Info(), b.samples).spots(0);
    EXPECT_FALSE(s.sutured());
    EXPECT_FALSE(s.meets_bar());
  }
}

TEST(Metrics, ABounceIsADipBelowATenthOfFdForMoreThanFiveMilliseconds) {
  for (int dip : {5, 6, 20}) {
    Builder b = OneSpot(0.0, 0.05);
    // A dip in the middle of the dwell (tick 70), from sample 10 for `dip` samples.
    auto& t = b.samples[70];
    ASSERT_EQ(t.phase, kDwell);
    for (int j = 10; j < 10 + dip; ++j) t.normal_force_n[static_cast<size_t>(j)] = 0.04;
    const auto s = ComputeSummary(Info(), b.samples).spots(0);
    EXPECT_EQ(s.bounces(), dip > 5 ? 1u : 0u) << "dip of " << dip << " samples";
  }
  // A dip across a tick boundary counts too (samples 30..32 of one tick and 0..2 of the next: 6 ms).
  Builder b = OneSpot(0.0, 0.05);
  for (int j = 30; j < 33; ++j) b.samples[70].normal_force_n[static_cast<size_t>(j)] = 0.0;
  for (int j = 0; j < 3; ++j) b.samples[71].normal_force_n[static_cast<size_t>(j)] = 0.0;
  EXPECT_EQ(ComputeSummary(Info(), b.samples).spots(0).bounces(), 1u);
}

TEST(Metrics, JsonUsesTheProtoFieldNames) {
  Builder b = OneSpot(0.01, 0.05);
  const std::string json = ToJson(ComputeSummary(Info(), b.samples));
  EXPECT_NE(json.find("\"mean_force_error_n\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"spots_sutured\": 1"), std::string::npos) << json;
  EXPECT_NE(FormatTable(ComputeSummary(Info(), b.samples)).find("sutured 1/1"), std::string::npos);
}

}  // namespace
}  // namespace hfv::metrics
