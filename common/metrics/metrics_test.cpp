// The bar's figures on synthetic records whose answers are known by construction.
#include <gtest/gtest.h>

#include <cmath>

#include "metrics/run_metrics.hpp"

namespace hfv::metrics {
namespace {

constexpr std::uint32_t kHome = 1, kSelect = 2, kServo = 3, kDwell = 4, kStitch = 5, kRetract = 6, kHold = 8;
constexpr double kPi = 3.14159265358979323846;

// The flat skin's spot frame at the origin: z the inward normal -z_W.
frames::Pose FlatSpot() {
  frames::Pose X = frames::Pose::Identity();
  X.linear() = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  return X;
}

struct Builder {
  std::vector<TickSample> samples;
  std::uint64_t tick = 0;
  std::array<std::uint32_t, 16> status{};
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
    samples.push_back(t);
    return samples.back();
  }
};

RunInfo Info(const Builder& b) {
  RunInfo info;
  info.f_d_n = 0.5;
  info.f_max_n = 3.0;
  info.X_WS = {FlatSpot()};
  info.ticks_total = b.samples.size();
  return info;
}

// One attempt: servo, the contact ramp, dwell, stitch, retract.
void Attempt(Builder& b, double dwell_offset_n, double overshoot_n, bool stitched = true) {
  for (int k = 0; k < 20; ++k) b.Add(kServo, 0, [](int) { return 0.0; });  // free approach
  for (int k = 0; k < 10; ++k) {  // contact: ramp 0 -> f_d + overshoot over 330 samples
    b.Add(kServo, 0, [&, k](int j) { return (0.5 + overshoot_n) * (33.0 * k + j) / 330.0; });
  }
  for (int k = 0; k < 61; ++k) {
    auto& t = b.Add(kDwell, 0, [&](int j) { return 0.5 + dwell_offset_n * ((j % 2) ? 1.0 : -1.0); });
    t.tip_W = frames::Vec3(0.00024, 0.00032, -0.001);  // 0.4 mm from the spot centre in the skin's tangent plane
  }
  if (stitched) {
    b.status[0] = 2;
    for (int k = 0; k < 5; ++k) b.Add(kStitch, 0, [](int) { return 0.5; }).servo_error_px_reported = 0.2;
  }
  for (int k = 0; k < 10; ++k) b.Add(kRetract, 0, [k](int) { return k < 2 ? 0.3 : 0.0; });
}

// Home, one attempt, home.
Builder OneSpot(double dwell_offset_n, double overshoot_n) {
  Builder b;
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  Attempt(b, dwell_offset_n, overshoot_n);
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  return b;
}

TEST(Metrics, FiguresOfAGoodSpot) {
  Builder b = OneSpot(0.01, 0.05);
  const report::RunSummary r = ComputeSummary(Info(b), b.samples);
  ASSERT_EQ(r.spots_size(), 1);
  const report::SpotSummary& s = r.spots(0);
  EXPECT_TRUE(s.sutured());
  EXPECT_EQ(s.attempts(), 1u);
  EXPECT_NEAR(s.peak_force_n(), 0.55 * 329.0 / 330.0, 1e-12);
  EXPECT_EQ(s.bounces(), 0u);
  // Contact: the first sample > 0.05 N of the ramp 0.55 i / 330 is i = 31 (tick 30, sample 31); the ramp enters
  // f_d +- 10 % at i = 270 and stays there: settle_s = 239 samples.
  EXPECT_NEAR(s.time_to_contact_s(), (30 * 0.033 - 1 * 0.001) - 10 * 0.033, 1e-9);
  EXPECT_TRUE(s.settled());
  EXPECT_NEAR(s.settle_s(), 0.239, 1e-9);
  // The settled contact: ramp samples 270..329, the dwell, the stitch; up to the retract.
  double sum = 0.0;
  for (int i = 270; i < 330; ++i) sum += std::abs(0.55 * i / 330.0 - 0.5);
  sum += 61 * 33 * 0.01;
  const double count = 60 + 61 * 33 + 5 * 33;
  EXPECT_NEAR(s.mean_force_error_n(), sum / count, 1e-12);
  EXPECT_NEAR(s.settled_s(), count * 0.001, 1e-9);
  // Pose figures over the ticks 38..105 (the ramp's tick 8 holds sample 270): 61 dwell ticks 0.4 mm off, 7 at 0.
  EXPECT_NEAR(s.placement_error_mm(), 0.4, 1e-9);
  EXPECT_NEAR(s.placement_mean_mm(), 0.4 * 61.0 / 68.0, 1e-9);
  EXPECT_NEAR(s.axis_angle_deg(), 0.0, 1e-6);
  EXPECT_NEAR(s.servo_error_px_reported(), 0.2, 1e-12);  // carried through from the contact's last tick
  EXPECT_TRUE(s.meets_bar()) << s.DebugString();
  EXPECT_TRUE(r.all_met_bar());
  EXPECT_EQ(r.ticks_judged(), r.ticks_total());
}

TEST(Metrics, ServoErrorIsReportedButBoundsNothing) {
  Builder b = OneSpot(0.01, 0.05);
  for (auto& t : b.samples) t.servo_error_px_reported = 25.0;
  const auto s = ComputeSummary(Info(b), b.samples).spots(0);
  EXPECT_NEAR(s.servo_error_px_reported(), 25.0, 1e-12);
  EXPECT_TRUE(s.meets_bar()) << s.DebugString();
}

TEST(Metrics, EachBoundFailsWhenCrossed) {
  {  // mean error 0.03 > 0.025
    Builder b = OneSpot(0.03, 0.05);
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    EXPECT_FALSE(s.meets_bar());
    ASSERT_EQ(s.failed_bounds_size(), 1) << s.DebugString();
    EXPECT_NE(s.failed_bounds(0).find("mean_force_error_n"), std::string::npos);
  }
  {  // peak 0.65 > 0.6 (in the ramp: it also leaves the band, so settling starts later but still within 2 s)
    Builder b = OneSpot(0.01, 0.16);
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    ASSERT_EQ(s.failed_bounds_size(), 1) << s.DebugString();
    EXPECT_NE(s.failed_bounds(0).find("peak_force_n"), std::string::npos);
  }
  {  // the tool tilted 6 degrees from the inward normal over the settled contact
    Builder b = OneSpot(0.01, 0.05);
    const double a = 6.0 * kPi / 180.0;
    for (auto& t : b.samples) t.tool_z_W = frames::Vec3(std::sin(a), 0.0, -std::cos(a));
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    EXPECT_NEAR(s.axis_angle_deg(), 6.0, 1e-9);
    EXPECT_NEAR(s.axis_mean_deg(), 6.0, 1e-9);
    ASSERT_EQ(s.failed_bounds_size(), 1);
    EXPECT_NE(s.failed_bounds(0).find("axis_angle_deg"), std::string::npos);
  }
  {  // one tick 0.6 mm off in the middle of the dwell: the worst counts
    Builder b = OneSpot(0.01, 0.05);
    b.samples[70].tip_W = frames::Vec3(0.0006, 0.0, 0.0);
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    EXPECT_NEAR(s.placement_error_mm(), 0.6, 1e-9);
    ASSERT_EQ(s.failed_bounds_size(), 1);
    EXPECT_NE(s.failed_bounds(0).find("placement_error_mm"), std::string::npos);
  }
  {  // never marked done
    Builder b = OneSpot(0.01, 0.05);
    for (auto& t : b.samples) t.spot_status[0] = 0;
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    EXPECT_FALSE(s.sutured());
    EXPECT_FALSE(s.meets_bar());
  }
  {  // settling slower than 2 s: the first 60 dwell ticks (1.98 s) 0.08 N off, then exact
    Builder b = OneSpot(0.0, 0.05);
    int dwell = 0;
    for (auto& t : b.samples) {
      if (t.phase == kDwell && dwell++ < 60) {
        for (double& f : t.normal_force_n) f = 0.58;
      }
    }
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    // From contact (tick 30, sample 31) to the first sample of dwell tick 61 (tick 100).
    EXPECT_NEAR(s.settle_s(), (100 * 0.033 - 32 * 0.001) - (30 * 0.033 - 1 * 0.001), 1e-9);
    ASSERT_EQ(s.failed_bounds_size(), 1) << s.DebugString();
    EXPECT_NE(s.failed_bounds(0).find("settle_s"), std::string::npos);
  }
}

TEST(Metrics, SettleBreaksAndRestarts) {
  // In the band from the ramp on, a break of 3 samples at 0.6 N in dwell tick 20 (tick 60), in the band again up to
  // the retract: the settled contact starts after the break, and its mean leaves the break out.
  Builder b = OneSpot(0.0, 0.0);
  for (int j = 10; j < 13; ++j) b.samples[60].normal_force_n[static_cast<size_t>(j)] = 0.6;
  const auto s = ComputeSummary(Info(b), b.samples).spots(0);
  EXPECT_TRUE(s.settled());
  // Contact: the ramp 0.5 i / 330 first exceeds 0.05 N at i = 34 (tick 31, sample 1); settled from tick 60's
  // sample 13 on.
  EXPECT_NEAR(s.settle_s(), (60 * 0.033 - 19 * 0.001) - (31 * 0.033 - 31 * 0.001), 1e-9);
  EXPECT_NEAR(s.mean_force_error_n(), 0.0, 1e-12);
  EXPECT_NEAR(s.settled_s(), ((61 - 20) * 33 - 13 + 5 * 33) * 0.001, 1e-9);
  EXPECT_TRUE(s.meets_bar()) << s.DebugString();
  // Out of the band at the contact's very last sample (the last stitch tick): never settled.
  Builder c = OneSpot(0.0, 0.0);
  for (auto& t : c.samples) {
    if (t.phase == kStitch) t.normal_force_n.back() = 0.7;
  }
  const auto n = ComputeSummary(Info(c), c.samples).spots(0);
  EXPECT_FALSE(n.settled());
  EXPECT_FALSE(n.meets_bar());
  EXPECT_NE(n.failed_bounds(0).find("not settled"), std::string::npos) << n.DebugString();
}

TEST(Metrics, ABounceIsADipBelowATenthOfFdForMoreThanFiveMilliseconds) {
  for (int dip : {5, 6, 20}) {
    Builder b = OneSpot(0.0, 0.05);
    // A dip in the middle of the dwell (tick 70), from sample 10 for `dip` samples.
    auto& t = b.samples[70];
    ASSERT_EQ(t.phase, kDwell);
    for (int j = 10; j < 10 + dip; ++j) t.normal_force_n[static_cast<size_t>(j)] = 0.04;
    const auto s = ComputeSummary(Info(b), b.samples).spots(0);
    EXPECT_EQ(s.bounces(), dip > 5 ? 1u : 0u) << "dip of " << dip << " samples";
  }
  // A dip across a tick boundary counts too (samples 30..32 of one tick and 0..2 of the next: 6 ms).
  Builder b = OneSpot(0.0, 0.05);
  for (int j = 30; j < 33; ++j) b.samples[70].normal_force_n[static_cast<size_t>(j)] = 0.0;
  for (int j = 0; j < 3; ++j) b.samples[71].normal_force_n[static_cast<size_t>(j)] = 0.0;
  EXPECT_EQ(ComputeSummary(Info(b), b.samples).spots(0).bounces(), 1u);
  // So does one in STITCH (the contact lasts until the retract), and none in the retract itself.
  Builder c = OneSpot(0.0, 0.05);
  for (auto& t : c.samples) {
    if (t.phase == kStitch && t.tick == 103) std::fill(t.normal_force_n.begin(), t.normal_force_n.end(), 0.0);
  }
  EXPECT_EQ(ComputeSummary(Info(c), c.samples).spots(0).bounces(), 1u);
}

TEST(Metrics, ARetriedSpotsNewApproachIsNotABounce) {
  // The first attempt touches down and is aborted (retract, home), the second one stitches: the force is 0 for
  // far more than 5 ms between them, and the retract's own fall to 0 is not judged either.
  Builder b;
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  Attempt(b, 0.0, 0.0, /*stitched=*/false);
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  b.Add(kSelect, -1, [](int) { return 0.0; });
  Attempt(b, 0.0, 0.0);
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  const auto s = ComputeSummary(Info(b), b.samples).spots(0);
  EXPECT_EQ(s.attempts(), 2u);
  EXPECT_EQ(s.bounces(), 0u);
  EXPECT_TRUE(s.meets_bar()) << s.DebugString();
  // The judged attempt is the second: its time to contact is from its own SERVO start.
  // (Its SERVO starts at tick 122, its contact is at tick 143, sample 1.)
  EXPECT_NEAR(s.time_to_contact_s(), 21 * 0.033 - 31 * 0.001, 1e-9);
  // A dip in the first attempt's dwell is a bounce of that attempt, and still counts.
  b.samples[40].normal_force_n.assign(33, 0.0);
  ASSERT_EQ(b.samples[40].phase, kDwell);
  EXPECT_EQ(ComputeSummary(Info(b), b.samples).spots(0).bounces(), 1u);
}

TEST(Metrics, APeakInAHoldTickCounts) {
  // The spot is current in HOLD: a hold in the dwell that presses to 0.7 N, then the retract and a new attempt.
  Builder b;
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  Attempt(b, 0.0, 0.0, /*stitched=*/false);
  // Turn the last 3 dwell ticks of the first attempt into HOLD ticks, one with a 0.7 N sample.
  size_t last_dwell = 0;
  for (size_t k = 0; k < b.samples.size(); ++k) {
    if (b.samples[k].phase == kDwell) last_dwell = k;
  }
  for (size_t k = last_dwell - 2; k <= last_dwell; ++k) b.samples[k].phase = kHold;
  b.samples[last_dwell - 1].normal_force_n[5] = 0.7;
  for (int k = 0; k < 10; ++k) b.Add(kHome, -1, [](int) { return 0.0; });
  Attempt(b, 0.0, 0.0);
  const auto s = ComputeSummary(Info(b), b.samples).spots(0);
  EXPECT_NEAR(s.peak_force_n(), 0.7, 1e-12);
  EXPECT_FALSE(s.meets_bar());
  ASSERT_EQ(s.failed_bounds_size(), 1) << s.DebugString();
  EXPECT_NE(s.failed_bounds(0).find("peak_force_n"), std::string::npos);
  // In a retract and a home-time hold naming the spot too.
  Builder c = OneSpot(0.0, 0.0);
  c.samples[c.samples.size() - 12].normal_force_n[0] = 0.65;  // a retract tick
  ASSERT_EQ(c.samples[c.samples.size() - 12].phase, kRetract);
  EXPECT_NEAR(ComputeSummary(Info(c), c.samples).spots(0).peak_force_n(), 0.65, 1e-12);
  // Peak tangential force: the max of the spot's ticks.
  c.samples[80].peak_tangential_force_n = 0.12;
  c.samples[2].peak_tangential_force_n = 0.5;  // a home tick: not the spot's
  EXPECT_NEAR(ComputeSummary(Info(c), c.samples).spots(0).peak_tangential_force_n(), 0.12, 1e-12);
}

TEST(Metrics, PlacementAndAxisOnATiltedSurface) {
  // The skin tilted 20 degrees about x_W: outward normal n = (0, -sin, cos), the spot frame's z = -n. The tip sits
  // 1 mm deep along the normal and 0.3 mm along the surface (tangent t = (0, cos, sin)) from the spot centre: the
  // depth is not a placement error. The tool along the inward normal has no axis error; along -z_W it has 20 deg.
  const double a = 20.0 * kPi / 180.0;
  const frames::Vec3 n(0.0, -std::sin(a), std::cos(a)), t(0.0, std::cos(a), std::sin(a));
  frames::Pose X_WS = frames::Pose::Identity();
  X_WS.linear().col(0) = frames::Vec3::UnitX();
  X_WS.linear().col(1) = -t;
  X_WS.linear().col(2) = -n;
  X_WS.translation() = frames::Vec3(0.01, 0.02, 0.003);
  for (bool along_normal : {true, false}) {
    Builder b = OneSpot(0.0, 0.0);
    for (auto& s : b.samples) {
      s.contact_normal_W = n;
      s.tool_z_W = along_normal ? frames::Vec3(-n) : frames::Vec3(-frames::Vec3::UnitZ());
      s.tip_W = X_WS.translation() - 0.001 * n + 0.0003 * t;
    }
    RunInfo info = Info(b);
    info.X_WS = {X_WS};
    const auto s = ComputeSummary(info, b.samples).spots(0);
    EXPECT_NEAR(s.placement_error_mm(), 0.3, 1e-9);
    EXPECT_NEAR(s.axis_angle_deg(), along_normal ? 0.0 : 20.0, 1e-6);
    EXPECT_EQ(s.meets_bar(), along_normal) << s.DebugString();
    // Graded in the world x-y plane instead, the placement would read 0.3 cos(20) mm plus the depth's share.
    EXPECT_GT(std::abs(1e3 * std::hypot(-0.001 * n.x() + 0.0003 * t.x(), -0.001 * n.y() + 0.0003 * t.y()) - 0.3), 0.05);
  }
}

TEST(Metrics, ImageErrorAgainstTheToolExactlyOnTheSpotAtTheSameInsertion) {
  ImageModel m;
  m.intrinsics = camera::DefaultIntrinsics();
  // Camera 0.1 m above the spot looking down (optical z = -z_W).
  m.X_WC = frames::Pose::Identity();
  m.X_WC.linear() = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  m.X_WC.translation() = frames::Vec3(0.0, 0.0, 0.1);
  m.sphere_radius_m = 0.0008;
  m.ee_corners_T = {frames::Vec3(0.006, 0.006, -0.005), frames::Vec3(-0.006, 0.006, -0.005),
                    frames::Vec3(-0.006, -0.006, -0.005), frames::Vec3(0.006, -0.004, -0.005)};
  const camera::PinholeCamera cam(m.intrinsics);
  auto image = [&](const frames::Pose& X_WT) {
    std::array<camera::Vec2, 4> px;
    for (size_t i = 0; i < 4; ++i) {
      camera::SphereImage img;
      EXPECT_EQ(camera::ProjectSphere(cam, m.X_WC.inverse() * (X_WT * m.ee_corners_T[i]), m.sphere_radius_m, &img),
                camera::SphereStatus::kOk);
      px[i] = img.centre_centred_px;
    }
    return px;
  };
  const double pen = 0.001;  // 1 mm in
  const frames::Pose X_on = FlatSpot() * Eigen::Translation3d(0.0, 0.0, pen);
  for (double dx : {0.0, 0.0004}) {
    Builder b = OneSpot(0.0, 0.0);
    const frames::Pose X_WT = Eigen::Translation3d(dx, 0.0, 0.0) * X_on;
    for (auto& s : b.samples) {
      s.penetration_m = pen;
      s.ee_image_px = image(X_WT);
    }
    RunInfo info = Info(b);
    info.image = m;
    const auto s = ComputeSummary(info, b.samples).spots(0);
    if (dx == 0.0) {
      EXPECT_NEAR(s.image_error_px(), 0.0, 1e-9);
    } else {
      // 0.4 mm at 96 mm from the camera (the plate 5 mm above the tip, 1 mm deep) with f = 800 px: about 3.3 px.
      const auto at = image(X_WT), on = image(X_on);
      double sum = 0.0;
      for (size_t i = 0; i < 4; ++i) sum += (at[i] - on[i]).squaredNorm();
      EXPECT_NEAR(s.image_error_px(), std::sqrt(sum / 4.0), 1e-9);
      EXPECT_NEAR(s.image_error_px(), 800.0 * 0.0004 / 0.096, 0.05);
    }
    EXPECT_TRUE(s.meets_bar()) << "image_error_px is reported, not bounded";
  }
}

TEST(Metrics, NormalEstimatesAgainstTheTrueSpotNormal) {
  // The PSM's RCM frame turned 90 deg about x_W and 30 deg about z_W (and moved): the controller reports its
  // normals in R, the judge grades them in W. The true inward normal of the flat spot is -z_W.
  frames::Pose X_WR = frames::Pose::Identity();
  X_WR.linear() = (Eigen::AngleAxisd(30.0 * kPi / 180.0, frames::Vec3::UnitZ()) *
                   Eigen::AngleAxisd(kPi / 2.0, frames::Vec3::UnitX()))
                      .toRotationMatrix();
  X_WR.translation() = frames::Vec3(0.1, -0.2, 0.15);
  // The inward normal tilted by `deg` towards azimuth `az` (both in W), as the controller would report it in R.
  auto tilted_R = [&](double deg, double az) {
    const double t = deg * kPi / 180.0;
    const frames::Vec3 n_W(std::sin(t) * std::cos(az), std::sin(t) * std::sin(az), -std::cos(t));
    return frames::Vec3(X_WR.linear().transpose() * n_W);
  };
  Builder b = OneSpot(0.0, 0.05);
  // The first contact (a force above 0.05 N) and the contact's last tick (the last before the retract).
  size_t contact = 0, last = 0;
  while (contact < b.samples.size() && b.samples[contact].normal_force_n.back() <= 0.05) ++contact;
  for (size_t k = 0; k < b.samples.size(); ++k) {
    if (b.samples[k].phase == kStitch) last = k;
  }
  ASSERT_EQ(contact, 30u);
  ASSERT_EQ(b.samples[last + 1].phase, kRetract);
  for (size_t k = 0; k < b.samples.size(); ++k) {
    TickSample& t = b.samples[k];
    t.control_reported = true;
    t.control_target_spot = t.current_spot;
    // Other ticks report other tilts: only the first contact's camera estimate and the last tick's target count.
    t.normal_camera_R_reported = tilted_R(k == contact ? 7.0 : 20.0, 0.3);
    t.normal_target_R_reported = tilted_R(k == last ? 1.5 : 12.0, -2.0);
    t.normal_samples_reported = static_cast<std::uint32_t>(k);
  }
  RunInfo info = Info(b);
  info.X_WR = X_WR;
  auto s = ComputeSummary(info, b.samples).spots(0);
  EXPECT_NEAR(s.normal_camera_error_deg(), 7.0, 1e-9);
  EXPECT_NEAR(s.normal_refined_error_deg(), 1.5, 1e-9);
  EXPECT_EQ(s.normal_refined_samples(), last);
  EXPECT_TRUE(s.meets_bar()) << "the normal estimates are reported, not bounded: " << s.DebugString();
  // Graded without turning R into W, the same reports would read far off (so the frame matters here).
  info.X_WR = frames::Pose::Identity();
  EXPECT_GT(std::abs(ComputeSummary(info, b.samples).spots(0).normal_camera_error_deg() - 7.0), 10.0);
  info.X_WR = X_WR;
  // On a tilted spot the truth is that spot's z: a camera estimate of -z_W is off by the tilt.
  {
    const double a = 20.0 * kPi / 180.0;
    frames::Pose X_WS = frames::Pose::Identity();
    X_WS.linear() = Eigen::AngleAxisd(a, frames::Vec3::UnitX()).toRotationMatrix() * FlatSpot().linear();
    Builder c = b;
    for (auto& t : c.samples) t.normal_camera_R_reported = tilted_R(0.0, 0.0);
    RunInfo tilted = info;
    tilted.X_WS = {X_WS};
    EXPECT_NEAR(ComputeSummary(tilted, c.samples).spots(0).normal_camera_error_deg(), 20.0, 1e-9);
  }
  // The status of the first contact's tick missing, or about another spot: absent (-1), not taken from a
  // neighbouring tick; the same for the last contact tick.
  Builder m = b;
  m.samples[contact].control_reported = false;
  m.samples[last].control_target_spot = 1;
  s = ComputeSummary(info, m.samples).spots(0);
  EXPECT_EQ(s.normal_camera_error_deg(), -1.0);
  EXPECT_EQ(s.normal_refined_error_deg(), -1.0);
  EXPECT_EQ(s.normal_refined_samples(), 0u);
  EXPECT_TRUE(s.meets_bar());
  const std::string table = FormatTable(ComputeSummary(info, m.samples));
  EXPECT_NE(table.find("camera@contact"), std::string::npos) << table;
  // A non-finite report is absent too.
  m.samples[contact].control_reported = true;
  m.samples[contact].normal_camera_R_reported = frames::Vec3(NAN, 0.0, 1.0);
  EXPECT_EQ(ComputeSummary(info, m.samples).spots(0).normal_camera_error_deg(), -1.0);
  // No contact at all: absent.
  Builder n = b;
  for (auto& t : n.samples) std::fill(t.normal_force_n.begin(), t.normal_force_n.end(), 0.0);
  s = ComputeSummary(info, n.samples).spots(0);
  EXPECT_EQ(s.normal_camera_error_deg(), -1.0);
  EXPECT_EQ(s.normal_refined_error_deg(), -1.0);
}

TEST(Metrics, EveryTickJudged) {
  Builder b = OneSpot(0.01, 0.05);
  RunInfo info = Info(b);
  const auto full = ComputeSummary(info, b.samples);
  EXPECT_EQ(full.ticks_judged(), b.samples.size());
  EXPECT_EQ(full.ticks_total(), b.samples.size());
  EXPECT_EQ(full.run_failed_bounds_size(), 0);
  EXPECT_TRUE(full.all_met_bar());
  // One ground-truth sample missing (a HOME tick: no spot figure changes): the run fails the bar.
  std::vector<TickSample> missing = b.samples;
  missing.erase(missing.begin() + 3);
  const auto r = ComputeSummary(info, missing);
  EXPECT_EQ(r.ticks_judged(), b.samples.size() - 1);
  EXPECT_TRUE(r.spots(0).meets_bar());
  EXPECT_FALSE(r.all_met_bar());
  ASSERT_EQ(r.run_failed_bounds_size(), 1);
  EXPECT_NE(r.run_failed_bounds(0).find("ticks_judged"), std::string::npos);
  EXPECT_NE(FormatTable(r).find("FAIL (run): ticks_judged"), std::string::npos);
  // A repeated tick does not make up for a missing one.
  missing.insert(missing.begin() + 5, missing[4]);
  const auto d = ComputeSummary(info, missing);
  EXPECT_EQ(d.ticks_judged(), b.samples.size() - 1);
  EXPECT_FALSE(d.all_met_bar());
  // Samples beyond the run's span are not judged ticks of it.
  info.ticks_total = b.samples.size() - 10;
  EXPECT_EQ(ComputeSummary(info, b.samples).ticks_judged(), info.ticks_total);
}

TEST(Metrics, JsonAndTable) {
  Builder b = OneSpot(0.01, 0.05);
  const auto r = ComputeSummary(Info(b), b.samples);
  const std::string json = ToJson(r);
  for (const char* field : {"\"mean_force_error_n\"", "\"settle_s\"", "\"image_error_px\"", "\"servo_error_px_reported\"",
                            "\"peak_tangential_force_n\"", "\"ticks_judged\"", "\"ticks_total\"",
                            "\"normal_camera_error_deg\": -1", "\"normal_refined_error_deg\": -1"}) {
    EXPECT_NE(json.find(field), std::string::npos) << field << "\n" << json;
  }
  EXPECT_NE(json.find("\"spots_sutured\": 1"), std::string::npos) << json;
  const std::string table = FormatTable(r);
  EXPECT_NE(table.find("sutured 1/1"), std::string::npos) << table;
  EXPECT_NE(table.find("settle_s"), std::string::npos) << table;
  EXPECT_NE(table.find("image_px"), std::string::npos) << table;
  EXPECT_NE(table.find("self-reported"), std::string::npos) << table;
  for (size_t at = 0, next; at < table.size(); at = next + 1) {
    next = table.find('\n', at);
    EXPECT_LE(next - at, 120u) << table.substr(at, next - at);
  }
}

}  // namespace
}  // namespace hfv::metrics
