#include "control/marker_height.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hfv::control {
namespace {

using frames::Pose;
using frames::Vec3;

constexpr double kTrueHeight = 0.0068;
constexpr double kToldHeight = 0.0060;

const std::array<Vec3, 4> kCorners = {Vec3(0.005, 0.004, 0.0), Vec3(-0.004, 0.005, 0.0), Vec3(-0.005, -0.004, 0.0),
                                      Vec3(0.006, -0.005, 0.0)};

// The camera above and beside the work, the RCM frame R elsewhere; X_CR as told is off by 1.4 deg and 2.5 mm.
struct Rig {
  Pose X_CR_true = Pose::Identity();
  Pose X_CR_told = Pose::Identity();
  Rig() {
    X_CR_true.linear() = frames::ExpSO3(Vec3(0.3, -0.5, 0.2));
    X_CR_true.translation() = Vec3(0.02, -0.01, 0.15);
    Pose err = Pose::Identity();
    err.linear() = frames::ExpSO3(Vec3(0.015, -0.012, 0.008));
    err.translation() = Vec3(0.0015, -0.002, 0.001);
    X_CR_told = err * X_CR_true;
  }
  // A tool pose in C: tip at p_C, axis turned from the camera's view axis by `tilt` about x and y, rolled by roll.
  Pose ToolInR(const Vec3& p_C, double tilt_x, double tilt_y, double roll) const {
    Pose X_CT = Pose::Identity();
    X_CT.linear() = frames::ExpSO3(Vec3(0.6 + tilt_x, tilt_y, 0.0)) * frames::ExpSO3(Vec3(0.0, 0.0, roll));
    X_CT.translation() = p_C;
    return X_CR_true.inverse() * X_CT;
  }
  std::array<Vec3, 4> Centres(const Pose& X_RT, std::mt19937* rng, double across_noise_m) const {
    std::normal_distribution<double> n(0.0, 1.0);
    std::array<Vec3, 4> c;
    for (size_t j = 0; j < 4; ++j) {
      const Vec3 q = X_CR_true * (X_RT * Vec3(kCorners[j].x(), kCorners[j].y(), -kTrueHeight));
      // Noise across the line of sight (image) and ten times more along it (PnP depth).
      const Vec3 los = q.normalized();
      Vec3 e(n(*rng), n(*rng), n(*rng));
      e = across_noise_m * (e - e.dot(los) * los) + 10.0 * across_noise_m * n(*rng) * los;
      c[j] = q + e;
    }
    return c;
  }
};

MarkerHeightParams Params() {
  MarkerHeightParams p;
  p.told_height_m = kToldHeight;
  return p;
}

TEST(MarkerHeight, LearnsTheHeightAndTheCameraErrorWhenTheAxisTurns) {
  const Rig rig;
  MarkerHeightEstimator est(Params(), rig.X_CR_told, kCorners);
  std::mt19937 rng(7);
  for (int i = 0; i < 200; ++i) {
    const double s = i / 200.0;
    const Vec3 p(0.01 * std::sin(6.0 * s), 0.008 * s, 0.11 + 0.01 * s);
    ASSERT_TRUE(est.Add(rig.ToolInR(p, 0.12 * s, -0.08 * s, 2.0 * s), rig.Centres(rig.ToolInR(p, 0.12 * s, -0.08 * s, 2.0 * s), &rng, 1e-5)));
  }
  MarkerHeightEstimate e;
  ASSERT_TRUE(est.Solve(&e));
  EXPECT_NEAR(e.height_m, kTrueHeight, 5e-5);
  EXPECT_LT(e.sigma_m, 1e-4);
  EXPECT_GT(e.axis_spread_rad, 0.03);
  // The camera pose's error is found too: told * Exp(-rotation) ~ true.
  const Pose err = rig.X_CR_told * rig.X_CR_true.inverse();
  EXPECT_NEAR((frames::LogSO3(err.linear()) + e.rotation_C).norm(), 0.0, 2e-3);
  EXPECT_LT(e.rms_across_m, 3e-5);
}

// An endoscope that moves between samples: each sample's camera C_i is the reference camera C0 turned and moved by
// the arm (X_CiC0, known from its encoders). The fit carries its prediction into C_i, and finds what it finds from
// a fixed camera; the same samples taken as if from C0 do not.
TEST(MarkerHeight, LearnsTheHeightFromAMovingCamera) {
  const Rig rig;
  MarkerHeightEstimator moving(Params(), rig.X_CR_told, kCorners);
  MarkerHeightEstimator as_if_fixed(Params(), rig.X_CR_told, kCorners);
  std::mt19937 rng(11);
  for (int i = 0; i < 200; ++i) {
    const double s = i / 200.0;
    const Vec3 p(0.01 * std::sin(6.0 * s), 0.008 * s, 0.11 + 0.01 * s);
    const Pose X_RT = rig.ToolInR(p, 0.12 * s, -0.08 * s, 2.0 * s);
    Pose X_CiC0 = Pose::Identity();
    X_CiC0.linear() = frames::ExpSO3(Vec3(0.0, 0.15 * s, -0.1 * s));
    X_CiC0.translation() = Vec3(0.0, 0.0, -0.01 * s);
    std::array<Vec3, 4> c0 = rig.Centres(X_RT, &rng, 1e-5);
    std::array<Vec3, 4> ci;
    for (size_t j = 0; j < 4; ++j) ci[j] = X_CiC0 * c0[j];
    ASSERT_TRUE(moving.Add(X_RT, ci, X_CiC0));
    ASSERT_TRUE(as_if_fixed.Add(X_RT, ci));
  }
  MarkerHeightEstimate e, wrong;
  ASSERT_TRUE(moving.Solve(&e));
  ASSERT_TRUE(as_if_fixed.Solve(&wrong));
  EXPECT_NEAR(e.height_m, kTrueHeight, 5e-5);
  EXPECT_LT(e.rms_across_m, 3e-5);
  const Pose err = rig.X_CR_told * rig.X_CR_true.inverse();
  EXPECT_NEAR((frames::LogSO3(err.linear()) + e.rotation_C).norm(), 0.0, 2e-3);
  EXPECT_GT(wrong.rms_across_m, 1e-3);  // the camera's motion left in the residual
}

TEST(MarkerHeight, PureTranslationLeavesTheHeightAtItsPrior) {
  const Rig rig;
  MarkerHeightEstimator est(Params(), rig.X_CR_told, kCorners);
  std::mt19937 rng(3);
  for (int i = 0; i < 200; ++i) {
    const double s = i / 200.0;
    const Pose X_RT = rig.ToolInR(Vec3(0.02 * s, -0.01 * s, 0.11 + 0.02 * s), 0.0, 0.0, 1.5 * s);  // roll only
    ASSERT_TRUE(est.Add(X_RT, rig.Centres(X_RT, &rng, 1e-5)));
  }
  MarkerHeightEstimate e;
  ASSERT_TRUE(est.Solve(&e));
  // Without a turn of the axis the height is not observable: its sigma stays near the prior's 2 mm.
  EXPECT_GT(e.sigma_m, 1e-3);
  EXPECT_LT(e.axis_spread_rad, 1e-9);
}

TEST(MarkerHeight, RejectsBadInput) {
  const Rig rig;
  MarkerHeightEstimator est(Params(), rig.X_CR_told, kCorners);
  MarkerHeightEstimate e;
  EXPECT_FALSE(est.Solve(&e));
  std::array<Vec3, 4> c{Vec3(0, 0, 0.1), Vec3(0, 0, 0.1), Vec3(0, 0, 0.1), Vec3(0, 0, NAN)};
  EXPECT_FALSE(est.Add(Pose::Identity(), c));
  EXPECT_EQ(est.size(), 0u);
  MarkerHeightParams bad = Params();
  bad.along_sigma_m = 0.0;
  EXPECT_THROW(MarkerHeightEstimator(bad, rig.X_CR_told, kCorners), std::invalid_argument);
}

}  // namespace
}  // namespace hfv::control
