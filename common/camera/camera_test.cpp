#include "camera/pinhole.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>

#include "frames/frames.hpp"

namespace hfv::camera {
namespace {

using frames::Pose;
using frames::Vec3;
using frames::Vec6;

Vec3 RandomPointInView(std::mt19937& rng, double z_min, double z_max) {
  std::uniform_real_distribution<double> uz(z_min, z_max);
  std::uniform_real_distribution<double> uxy(-0.3, 0.3);  // within ~ +-240 px of the centre at f = 800
  const double z = uz(rng);
  return Vec3(uxy(rng) * z, uxy(rng) * z * 0.75, z);
}

Vec6 RandomTwist(std::mt19937& rng, double v_scale, double w_scale) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec6 xi;
  for (int i = 0; i < 3; ++i) xi[i] = v_scale * u(rng);
  for (int i = 3; i < 6; ++i) xi[i] = w_scale * u(rng);
  return xi;
}

TEST(Camera, DefaultsAndProjection) {
  const PinholeCamera cam(DefaultIntrinsics());
  EXPECT_EQ(cam.intrinsics().width_px, 640);
  EXPECT_EQ(cam.intrinsics().height_px, 480);
  Vec2 uv;
  ASSERT_EQ(cam.Project(Vec3(0, 0, 0.1), &uv), ProjectStatus::kOk);
  EXPECT_NEAR(uv.x(), 319.5, 1e-12);
  EXPECT_NEAR(uv.y(), 239.5, 1e-12);
  // x right, y down: a point right of and below the axis lands right of and below the centre.
  ASSERT_EQ(cam.ProjectCentred(Vec3(0.01, 0.005, 0.1), &uv), ProjectStatus::kOk);
  EXPECT_NEAR(uv.x(), 80.0, 1e-12);
  EXPECT_NEAR(uv.y(), 40.0, 1e-12);
  EXPECT_TRUE(cam.InImage(Vec2(0, 0)));
  EXPECT_FALSE(cam.InImage(Vec2(640, 10)));
  const Vec2 before = uv;
  EXPECT_EQ(cam.Project(Vec3(0, 0, -0.1), &uv), ProjectStatus::kBehindCamera);
  EXPECT_EQ(cam.Project(Vec3(NAN, 0, 0.1), &uv), ProjectStatus::kNotFinite);
  EXPECT_EQ(uv, before);
}

TEST(Camera, ValidationNamesTheField) {
  Intrinsics k = DefaultIntrinsics();
  k.fy_px = -3.0;
  try {
    PinholeCamera cam(k);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("fy_px"), std::string::npos) << what;
    EXPECT_NE(what.find("-3"), std::string::npos) << what;
  }
  k = DefaultIntrinsics();
  k.cx_px = 700.0;
  EXPECT_THROW(PinholeCamera{k}, std::invalid_argument);
  k = DefaultIntrinsics();
  k.width_px = 0;
  EXPECT_THROW(PinholeCamera{k}, std::invalid_argument);
}

// With fx = fy the matrix is exactly the form of docs/METHOD.md §Features.
TEST(Camera, InteractionIsTextbookForm) {
  const PinholeCamera cam(DefaultIntrinsics());
  const double f = 800.0;
  const double u = 37.0;
  const double v = -112.0;
  const double Z = 0.09;
  Mat26 L;
  ASSERT_EQ(cam.PointInteraction(Vec2(u, v), Z, &L), InteractionStatus::kOk);
  Mat26 ref;
  ref << -f / Z, 0, u / Z, u * v / f, -(f * f + u * u) / f, v,  //
      0, -f / Z, v / Z, (f * f + v * v) / f, -u * v / f, -u;
  EXPECT_LT((L - ref).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(cam.PointInteraction(Vec2(u, v), 0.0, &L), InteractionStatus::kBadDepth);
}

// L equals a central finite difference of the projection of a static point seen by a moving camera
// (camera pose X_WC -> X_WC exp(h xi), so p_C -> exp(h xi)^-1 p_C, i.e. dp/dt = -v - w x p).
void CheckFiniteDifference(const Intrinsics& k, unsigned seed) {
  const PinholeCamera cam(k);
  std::mt19937 rng(seed);
  double worst_rel = 0.0;
  for (int trial = 0; trial < 1000; ++trial) {
    const Vec3 p = RandomPointInView(rng, 0.05, 0.15);
    const Vec6 xi = RandomTwist(rng, 0.05, 0.5);
    const double h = 1e-6;
    const Vec3 p_plus = frames::ExpSE3(h * xi).inverse() * p;
    const Vec3 p_minus = frames::ExpSE3(-h * xi).inverse() * p;
    // The point's velocity in the camera frame is -v - w x p.
    const Vec3 dp = (p_plus - p_minus) / (2 * h);
    const Vec3 dp_expected = -xi.head<3>() - xi.tail<3>().cross(p);
    EXPECT_LT((dp - dp_expected).norm(), 1e-7 * (1.0 + dp_expected.norm()));
    Vec2 s_plus;
    Vec2 s_minus;
    Vec2 s;
    ASSERT_EQ(cam.ProjectCentred(p_plus, &s_plus), ProjectStatus::kOk);
    ASSERT_EQ(cam.ProjectCentred(p_minus, &s_minus), ProjectStatus::kOk);
    ASSERT_EQ(cam.ProjectCentred(p, &s), ProjectStatus::kOk);
    const Vec2 fd = (s_plus - s_minus) / (2 * h);
    Mat26 L;
    ASSERT_EQ(cam.PointInteraction(s, p.z(), &L), InteractionStatus::kOk);
    const Vec2 analytic = L * xi;
    const double rel = (fd - analytic).norm() / (1.0 + analytic.norm());
    worst_rel = std::max(worst_rel, rel);
    EXPECT_LT(rel, 1e-5) << "p " << p.transpose() << " xi " << xi.transpose();
  }
  std::printf("[camera] fx=%.0f fy=%.0f: worst relative |L xi - finite difference| over 1000 points = %.2e\n",
              k.fx_px, k.fy_px, worst_rel);
}

TEST(Camera, InteractionMatchesFiniteDifference) { CheckFiniteDifference(DefaultIntrinsics(), 11); }

TEST(Camera, InteractionMatchesFiniteDifferenceAnisotropic) {
  Intrinsics k = DefaultIntrinsics();
  k.fx_px = 780.0;
  k.fy_px = 830.0;
  k.cx_px = 310.0;
  k.cy_px = 250.0;
  CheckFiniteDifference(k, 12);
}

TEST(Camera, StackedAndDepthChoices) {
  const PinholeCamera cam(DefaultIntrinsics());
  std::mt19937 rng(5);
  Vec3 p[4];
  Vec3 q[4];
  for (int i = 0; i < 4; ++i) {
    p[i] = RandomPointInView(rng, 0.05, 0.15);
    q[i] = RandomPointInView(rng, 0.05, 0.15);
  }
  Features s;
  Features s_star;
  Depths Z;
  Depths Z_star;
  ASSERT_EQ(cam.ProjectFeatures(p, &s, &Z), ProjectStatus::kOk);
  ASSERT_EQ(cam.ProjectFeatures(q, &s_star, &Z_star), ProjectStatus::kOk);
  Mat86 Lc;
  Mat86 Ld;
  Mat86 Lm;
  ASSERT_EQ(cam.Interaction(DepthChoice::kCurrent, s, Z, s_star, Z_star, &Lc), InteractionStatus::kOk);
  ASSERT_EQ(cam.Interaction(DepthChoice::kDesired, s, Z, s_star, Z_star, &Ld), InteractionStatus::kOk);
  ASSERT_EQ(cam.Interaction(DepthChoice::kMean, s, Z, s_star, Z_star, &Lm), InteractionStatus::kOk);
  for (int i = 0; i < 4; ++i) {
    Mat26 Li;
    ASSERT_EQ(cam.PointInteraction(s.segment<2>(2 * i), Z(i), &Li), InteractionStatus::kOk);
    EXPECT_EQ((Lc.middleRows<2>(2 * i) - Li).norm(), 0.0);
  }
  EXPECT_LT((Lm - 0.5 * (Lc + Ld)).norm(), 1e-9);
  Depths bad = Z;
  bad(2) = -1.0;
  EXPECT_EQ(cam.Interaction(DepthChoice::kMean, s, bad, s_star, Z_star, &Lm), InteractionStatus::kBadDepth);
}

TEST(Camera, PseudoInverse) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  Mat86 A;
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = n(rng);
  Mat68 P;
  double s_min = 0;
  double s_max = 0;
  ASSERT_EQ(PseudoInverse(A, 0.0, &P, &s_min, &s_max), PinvStatus::kOk);
  EXPECT_LT((A * P * A - A).norm(), 1e-10);
  EXPECT_LT((P * A - Eigen::Matrix<double, 6, 6>::Identity()).norm(), 1e-10);
  EXPECT_GT(s_max, s_min);
  const double lambda = 0.3;
  ASSERT_EQ(PseudoInverse(A, lambda, &P), PinvStatus::kOk);
  const Mat68 ref = (A.transpose() * A + lambda * lambda * Eigen::Matrix<double, 6, 6>::Identity()).inverse() *
                    A.transpose();
  EXPECT_LT((P - ref).norm(), 1e-10);
  // Rank-deficient: a repeated column is detected and the plain inverse still satisfies A A+ A = A.
  A.col(5) = A.col(4);
  EXPECT_EQ(PseudoInverse(A, 0.0, &P), PinvStatus::kRankDeficient);
  EXPECT_LT((A * P * A - A).norm(), 1e-9);
  A(0, 0) = NAN;
  EXPECT_EQ(PseudoInverse(A, 0.0, &P), PinvStatus::kNotFinite);
}

// Eye-to-hand sign: the tool (the points) moved by the twist -K L^+ e, applied to the points as a motion expressed
// at the camera origin in camera axes (p <- exp(xi_C) p), reduces e = s* - s, for every depth choice.
TEST(Camera, EyeToHandSignReducesError) {
  const PinholeCamera cam(DefaultIntrinsics());
  const Vec3 plate_T[4] = {Vec3(0.005, 0.001, 0), Vec3(-0.004, 0.006, 0), Vec3(-0.006, -0.003, 0),
                           Vec3(0.003, -0.005, 0)};
  std::mt19937 rng(3);
  for (DepthChoice choice : {DepthChoice::kCurrent, DepthChoice::kDesired, DepthChoice::kMean}) {
    for (int trial = 0; trial < 20; ++trial) {
      const Pose X_CT_star = Pose(Eigen::Translation3d(0.0, 0.0, 0.1)) * frames::ExpSE3(RandomTwist(rng, 0.01, 0.3));
      Pose X_CT = X_CT_star * frames::ExpSE3(RandomTwist(rng, 0.004, 0.1));
      Vec3 p_star[4];
      for (int i = 0; i < 4; ++i) p_star[i] = X_CT_star * plate_T[i];
      Features s_star;
      Depths Z_star;
      ASSERT_EQ(cam.ProjectFeatures(p_star, &s_star, &Z_star), ProjectStatus::kOk);
      double e0 = 0;
      double e_prev = 0;
      for (int it = 0; it < 60; ++it) {
        Vec3 p[4];
        for (int i = 0; i < 4; ++i) p[i] = X_CT * plate_T[i];
        Features s;
        Depths Z;
        ASSERT_EQ(cam.ProjectFeatures(p, &s, &Z), ProjectStatus::kOk);
        const Features e = s_star - s;
        if (it == 0) e0 = e.norm();
        if (it > 0 && it < 5) {
          EXPECT_LT(e.norm(), e_prev) << "iteration " << it;
        }
        e_prev = e.norm();
        Mat86 L;
        ASSERT_EQ(cam.Interaction(choice, s, Z, s_star, Z_star, &L), InteractionStatus::kOk);
        Mat68 Lp;
        PseudoInverse(L, 0.0, &Lp);
        const Vec6 xi_C = -0.3 * Lp * e;
        X_CT = frames::ExpSE3(xi_C) * X_CT;  // the tool moves; the camera stays
      }
      EXPECT_LT(e_prev, 1e-3 * e0) << "choice " << static_cast<int>(choice);
    }
  }
}

// Brute force: rasterise the sphere at sub-pixel resolution (a sample is inside if its ray hits the sphere) and
// compare the centroid and area with the analytic ellipse.
TEST(Camera, SphereEllipseMatchesRasterisation) {
  const PinholeCamera cam(DefaultIntrinsics());
  const struct {
    Vec3 c;
    double r;
  } cases[] = {{Vec3(0.02, 0.012, 0.05), 1e-3}, {Vec3(-0.03, 0.02, 0.09), 1e-3}, {Vec3(0.0, 0.0, 0.1), 1e-3},
               {Vec3(0.015, -0.02, 0.06), 2e-3}};
  for (const auto& cs : cases) {
    SphereImage img;
    ASSERT_EQ(ProjectSphere(cam, cs.c, cs.r, &img), SphereStatus::kOk);
    Vec2 centre_proj;
    ASSERT_EQ(cam.Project(cs.c, &centre_proj), ProjectStatus::kOk);
    const double step = 0.02;  // px
    const double half = 3.0 * 800.0 * cs.r / cs.c.z() + 2.0;
    double n = 0;
    Vec2 sum = Vec2::Zero();
    for (double du = -half; du <= half; du += step) {
      for (double dv = -half; dv <= half; dv += step) {
        const Vec2 uv = centre_proj + Vec2(du, dv);
        const Vec3 d((uv.x() - 319.5) / 800.0, (uv.y() - 239.5) / 800.0, 1.0);
        const double t = d.dot(cs.c) / d.squaredNorm();
        if (t > 0 && (t * d - cs.c).squaredNorm() <= cs.r * cs.r) {
          n += 1;
          sum += uv;
        }
      }
    }
    const Vec2 centroid = sum / n;
    const double area = n * step * step;
    const double shift = (img.centre_px - centre_proj).norm();
    std::printf("[camera] sphere c=(%.3f %.3f %.3f) r=%.1f mm: ellipse-vs-raster centre %.4f px, area %.1f vs %.1f "
                "px^2, ellipse centre - centre projection %.4f px\n",
                cs.c.x(), cs.c.y(), cs.c.z(), cs.r * 1e3, (img.centre_px - centroid).norm(), img.area_px2, area,
                shift);
    EXPECT_LT((img.centre_px - centroid).norm(), 0.005);
    EXPECT_NEAR(img.area_px2, area, 2e-3 * img.area_px2);
    // The shape matrix puts the raster boundary on the ellipse: a sample on the ellipse's boundary along u.
    const double a_u = 1.0 / std::sqrt(img.shape_px(0, 0) - img.shape_px(0, 1) * img.shape_px(0, 1) / img.shape_px(1, 1));
    EXPECT_GT(a_u, 0.0);
    EXPECT_NEAR(M_PI / std::sqrt(img.shape_px.determinant()), img.area_px2, 1e-9 * img.area_px2);
  }
  // Off axis the ellipse centre differs measurably from the projection of the centre.
  SphereImage img;
  Vec2 centre_proj;
  ASSERT_EQ(ProjectSphere(cam, Vec3(0.02, 0.012, 0.05), 1e-3, &img), SphereStatus::kOk);
  ASSERT_EQ(cam.Project(Vec3(0.02, 0.012, 0.05), &centre_proj), ProjectStatus::kOk);
  EXPECT_GT((img.centre_px - centre_proj).norm(), 0.1);
}

TEST(Camera, SphereCentreApproachesCentreProjection) {
  const PinholeCamera cam(DefaultIntrinsics());
  const Vec3 c(0.025, -0.015, 0.07);
  Vec2 centre_proj;
  ASSERT_EQ(cam.Project(c, &centre_proj), ProjectStatus::kOk);
  double prev = 1e9;
  for (double r : {2e-3, 1e-3, 1e-4, 1e-5}) {
    SphereImage img;
    ASSERT_EQ(ProjectSphere(cam, c, r, &img), SphereStatus::kOk);
    const double d = (img.centre_px - centre_proj).norm();
    EXPECT_LT(d, prev);
    prev = d;
    // The offset is second order in r: f |c_xy| (c_z / (c_z^2 - r^2) - 1 / c_z) = f |c_xy| r^2 / (c_z (c_z^2 - r^2)).
    const double expected = 800.0 * c.head<2>().norm() * r * r / (c.z() * (c.z() * c.z() - r * r));
    EXPECT_NEAR(d, expected, 1e-9 + 1e-6 * expected);
  }
  EXPECT_LT(prev, 1e-5);
  SphereImage img;
  EXPECT_EQ(ProjectSphere(cam, Vec3(0, 0, 0.001), 0.002, &img), SphereStatus::kNotAnEllipse);
  EXPECT_EQ(ProjectSphere(cam, c, 0.0, &img), SphereStatus::kNotAnEllipse);
}

}  // namespace
}  // namespace hfv::camera
