#include "surface/surface.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace hfv::surface {
namespace {

using frames::Vec3;

std::vector<SurfaceParameters> Shapes() {
  std::vector<SurfaceParameters> out;
  SurfaceParameters flat;
  out.push_back(flat);
  SurfaceParameters tilted;
  tilted.tilt_rad = 0.5235987755982988;  // 30 degrees
  tilted.tilt_azimuth_rad = 0.785398;
  tilted.ref_x_m = 0.01;
  tilted.ref_z_m = 0.002;
  out.push_back(tilted);
  SurfaceParameters cyl;
  cyl.shape = Shape::kCylinder;
  cyl.radius_m = 0.04;
  cyl.axis_azimuth_rad = 0.4;
  cyl.ref_y_m = 0.003;
  out.push_back(cyl);
  SurfaceParameters bumps;
  bumps.shape = Shape::kHeightField;
  bumps.num_bumps = 3;
  bumps.bumps[0] = {0.01, 0.0, 0.006, 0.015};
  bumps.bumps[1] = {-0.02, 0.01, -0.004, 0.02};
  bumps.bumps[2] = {0.0, -0.015, 0.003, 0.018};
  out.push_back(bumps);
  return out;
}

class SurfaceTest : public ::testing::TestWithParam<int> {
 protected:
  Surface s{Shapes()[static_cast<size_t>(GetParam())]};
};

// The normal of Above is the finite-difference normal of the height graph.
TEST_P(SurfaceTest, NormalIsTheGraphsFiniteDifferenceNormal) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-0.025, 0.025);
  const double h = 1e-6;
  for (int i = 0; i < 200; ++i) {
    const double x = xy(rng), y = xy(rng);
    const SurfacePoint p = s.Above(x, y);
    ASSERT_TRUE(p.ok);
    const double zx = (s.Above(x + h, y).point_W.z() - s.Above(x - h, y).point_W.z()) / (2 * h);
    const double zy = (s.Above(x, y + h).point_W.z() - s.Above(x, y - h).point_W.z()) / (2 * h);
    const Vec3 n_fd = Vec3(-zx, -zy, 1).normalized();
    EXPECT_NEAR((p.normal_W - n_fd).norm(), 0.0, 1e-6) << x << " " << y;
    EXPECT_NEAR(p.normal_W.norm(), 1.0, 1e-12);
    EXPECT_GT(p.normal_W.z(), 0.0);
  }
}

// Nearest: the closest point lies on the surface, the offset is along its normal, the signed distance is the
// offset's length with the side's sign, and no sampled surface point nearby is closer.
TEST_P(SurfaceTest, NearestIsOnTheSurfaceAlongItsNormalAndClosest) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> xy(-0.02, 0.02), off(-0.008, 0.008);
  for (int i = 0; i < 200; ++i) {
    const SurfacePoint base = s.Above(xy(rng), xy(rng));
    const double d = off(rng);
    const Vec3 p = base.point_W + d * base.normal_W;
    const Closest c = s.Nearest(p);
    ASSERT_TRUE(c.ok);
    const SurfacePoint on = s.Above(c.point_W.x(), c.point_W.y());
    EXPECT_NEAR(on.point_W.z(), c.point_W.z(), 1e-10);
    EXPECT_NEAR((c.normal_W - on.normal_W).norm(), 0.0, 1e-9);
    EXPECT_NEAR(c.signed_distance_m, d, 1e-9) << "offset along the normal of the point it came from";
    EXPECT_NEAR((p - c.point_W - c.signed_distance_m * c.normal_W).norm(), 0.0, 1e-9);
    for (double dx = -0.002; dx <= 0.002; dx += 0.0005) {
      for (double dy = -0.002; dy <= 0.002; dy += 0.0005) {
        const SurfacePoint q = s.Above(c.point_W.x() + dx, c.point_W.y() + dy);
        if (q.ok) {
          EXPECT_GE((p - q.point_W).norm(), std::abs(c.signed_distance_m) - 1e-12);
        }
      }
    }
  }
}

// A ray from above hits the surface point it was aimed at, with the outward normal there.
TEST_P(SurfaceTest, RaycastFindsThePointItWasAimedAt) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> xy(-0.02, 0.02);
  const Vec3 eye(0.005, -0.04, 0.11);
  for (int i = 0; i < 200; ++i) {
    const SurfacePoint target = s.Above(xy(rng), xy(rng));
    const Vec3 dir = target.point_W - eye;
    if (dir.dot(target.normal_W) >= 0.0) continue;  // seen from behind
    double t = 0.0;
    Vec3 n;
    ASSERT_TRUE(s.Raycast(eye, dir, 1e-4, 10.0, &t, &n));
    const Vec3 hit = eye + t * dir;
    // The first hit is the target itself unless the surface occludes it (only possible on the bumps).
    if (s.Parameters().shape != Shape::kHeightField) {
      EXPECT_NEAR((hit - target.point_W).norm(), 0.0, 1e-9);
    }
    EXPECT_NEAR(s.Above(hit.x(), hit.y()).point_W.z(), hit.z(), 1e-9);
    EXPECT_NEAR((n - s.Above(hit.x(), hit.y()).normal_W).norm(), 0.0, 1e-9);
    EXPECT_LE(t, 1.0 + 1e-9);
  }
}

// TangentAlong is perpendicular to the normal and lies above the horizontal direction asked for.
TEST_P(SurfaceTest, TangentLiesInTheTangentPlane) {
  for (double a = 0.0; a < 6.28; a += 0.5) {
    const Vec3 t = s.TangentAlong(0.004, -0.003, std::cos(a), std::sin(a));
    const Vec3 n = s.Above(0.004, -0.003).normal_W;
    EXPECT_NEAR(t.dot(n), 0.0, 1e-12);
    EXPECT_NEAR(t.norm(), 1.0, 1e-12);
    EXPECT_NEAR(std::atan2(t.y(), t.x()), std::atan2(std::sin(a), std::cos(a)), 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, SurfaceTest, ::testing::Values(0, 1, 2, 3));

TEST(Surface, TiltedPlaneNormalAndCylinderCrest) {
  SurfaceParameters p;
  p.tilt_rad = 0.2;
  p.tilt_azimuth_rad = 1.0;
  const Surface plane(p);
  const Vec3 n = plane.Above(0, 0).normal_W;
  EXPECT_NEAR(std::acos(n.z()), 0.2, 1e-12);
  EXPECT_NEAR(std::atan2(n.y(), n.x()), 1.0, 1e-12);
  SurfaceParameters c;
  c.shape = Shape::kCylinder;
  c.radius_m = 0.06;
  c.ref_z_m = 0.001;
  const Surface cyl(c);
  EXPECT_NEAR(cyl.Above(0.03, 0.0).point_W.z(), 0.001, 1e-15) << "the crest runs along the axis (x_W)";
  EXPECT_NEAR(cyl.Above(0.0, 0.01).point_W.z(), 0.001 - 0.06 + std::sqrt(0.06 * 0.06 - 0.0001), 1e-15);
  EXPECT_FALSE(cyl.Above(0.0, 0.07).ok);
}

TEST(Surface, ValidationNamesTheField) {
  SurfaceParameters p;
  p.tilt_rad = 0.6;
  try {
    Surface s(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tilt_rad = 0.6"), std::string::npos) << e.what();
  }
  p = SurfaceParameters{};
  p.shape = Shape::kHeightField;
  p.num_bumps = 1;
  p.bumps[0].amplitude_m = 0.01;
  EXPECT_THROW(Surface{p}, std::invalid_argument);
  p.bumps[0].amplitude_m = 0.003;
  p.bumps[0].width_m = 0.01;
  EXPECT_THROW(Surface{p}, std::invalid_argument);
}

TEST(Surface, NonFiniteQueriesAreRefused) {
  const Surface s;
  EXPECT_FALSE(s.Above(NAN, 0).ok);
  EXPECT_FALSE(s.Nearest(Vec3(0, NAN, 0)).ok);
  double t;
  Vec3 n;
  EXPECT_FALSE(s.Raycast(Vec3(0, 0, 1), Vec3(0, 0, NAN), 0, 10, &t, &n));
}

}  // namespace
}  // namespace hfv::surface
