#include "render/render.hpp"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "camera/pinhole.hpp"

// Counts global allocations so that a test can show that the per-frame path allocates nothing.
namespace {
std::atomic<long> g_allocations{0};
}  // namespace
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
// Not inlined: GCC 12 would otherwise see free() on what operator new returned (-Wmismatched-new-delete).
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace hfv::render {
namespace {

using frames::Vec3;

const Rgb8 kRed{255, 0, 0};
const Rgb8 kGreen{0, 255, 0};
const Rgb8 kEeBlue{30, 60, 255};  // end-effector landmarks (their blue is high, red and green low)

RendererParams Params(double noise_sigma, double blur_sigma, std::uint64_t seed = 7) {
  RendererParams p;
  p.noise.noise_sigma_grey = noise_sigma;
  p.noise.blur_sigma_px = blur_sigma;
  p.noise.seed = seed;
  return p;
}

Scene SkinOnly() {
  Scene s;
  s.skin.centre_C_m = Vec3(0.0, 0.0, 0.2);  // behind every test object
  s.skin.normal_C = Vec3(0.0, 0.0, -1.0);
  s.skin.half_size_u_m = 0.5;
  s.skin.half_size_v_m = 0.5;
  return s;
}

void AddSphere(Scene* s, const Vec3& c, double r, Rgb8 colour) {
  s->spheres[s->num_spheres++] = Sphere{c, r, colour};
}

// Point at absolute pixel (u, v) and depth z.
Vec3 AtPixel(double u, double v, double z) {
  const camera::Intrinsics k = camera::DefaultIntrinsics();
  return Vec3((u - k.cx_px) * z / k.fx_px, (v - k.cy_px) * z / k.fy_px, z);
}

struct Blob {
  double cx = 0.0, cy = 0.0, area = 0.0;
};

// Coverage of a landmark measured on the image alone: in channel `ch`, where the landmark's colour is 0 and the
// background is bright, coverage = (background - image) / background (exact for any shading, since the
// landmark contributes 0 to that channel). Moments with OpenCV over the blob's box widened by `margin`.
Blob MeasureBlob(const cv::Mat& image, const cv::Mat& background, int ch, const cv::Rect& box) {
  cv::Mat cov(box.height, box.width, CV_32F);
  for (int y = 0; y < box.height; ++y) {
    for (int x = 0; x < box.width; ++x) {
      const double b = background.at<cv::Vec3b>(box.y + y, box.x + x)[ch];
      const double v = image.at<cv::Vec3b>(box.y + y, box.x + x)[ch];
      cov.at<float>(y, x) = static_cast<float>(std::max(0.0, std::min(1.0, (b - v) / b)));
    }
  }
  const cv::Moments m = cv::moments(cov, false);
  Blob blob;
  blob.area = m.m00;
  blob.cx = box.x + m.m10 / m.m00;
  blob.cy = box.y + m.m01 / m.m00;
  return blob;
}

cv::Rect BlobBox(const camera::SphereImage& img, int margin) {
  const double r = std::sqrt(img.area_px2 / M_PI) * 1.1 + margin;
  return cv::Rect(static_cast<int>(std::floor(img.centre_px.x() - r)),
                  static_cast<int>(std::floor(img.centre_px.y() - r)), static_cast<int>(2 * r + 2),
                  static_cast<int>(2 * r + 2)) &
         cv::Rect(0, 0, 640, 480);
}

struct Case {
  double u, v, z, r;
};

std::vector<Case> Cases() {
  std::vector<Case> cases;
  const double pixels[][2] = {{319.5, 239.5}, {327.3, 231.8}, {470.2, 150.6}, {120.7, 380.4},
                              {40.3, 35.8},   {600.6, 40.1},  {35.5, 445.2}, {604.9, 447.7}};
  for (const double z : {0.05, 0.1, 0.15}) {
    for (const auto& px : pixels) {
      for (const double r : {0.001, 0.0006}) cases.push_back({px[0], px[1], z, r});
    }
  }
  return cases;
}

// Renders each case (one red sphere on the skin) and returns the max centroid error and max relative area error.
void CentroidAndArea(const RendererParams& params, const char* label, double* max_err_px, double* max_area_rel) {
  Renderer renderer(params);
  const Scene bg_scene = SkinOnly();
  cv::Mat background, image;
  renderer.Render(bg_scene, 0, &background);
  *max_err_px = 0.0;
  *max_area_rel = 0.0;
  double sum_err2 = 0.0;
  int n = 0;
  for (const Case& c : Cases()) {
    Scene scene = SkinOnly();
    const Vec3 p = AtPixel(c.u, c.v, c.z);
    AddSphere(&scene, p, c.r, kRed);
    const RenderStats stats = renderer.Render(scene, 0, &image);
    ASSERT_EQ(stats.spheres_drawn, 1);
    camera::SphereImage truth;
    ASSERT_EQ(camera::ProjectSphere(renderer.camera(), p, c.r, &truth), camera::SphereStatus::kOk);
    const Blob blob = MeasureBlob(image, background, 1, BlobBox(truth, 2 + renderer.blur_radius_px()));
    const double err = std::hypot(blob.cx - truth.centre_px.x(), blob.cy - truth.centre_px.y());
    const double area_rel = blob.area / truth.area_px2 - 1.0;
    std::printf("[%s] u %6.1f v %6.1f z %.2f r %.1f mm: centroid err %.4f px (du %+.4f dv %+.4f), area %.2f px2 vs "
                "%.2f (%+.2f %%); ellipse centre - projected centre %.4f px\n",
                label, c.u, c.v, c.z, c.r * 1e3, err, blob.cx - truth.centre_px.x(), blob.cy - truth.centre_px.y(),
                blob.area, truth.area_px2, 100.0 * area_rel, std::hypot(truth.centre_px.x() - c.u,
                                                                       truth.centre_px.y() - c.v));
    *max_err_px = std::max(*max_err_px, err);
    *max_area_rel = std::max(*max_area_rel, std::abs(area_rel));
    sum_err2 += err * err;
    ++n;
  }
  std::printf("[%s] %d cases: centroid error max %.4f px, RMS %.4f px; area error max %.2f %%\n", label, n,
              *max_err_px, std::sqrt(sum_err2 / n), 100.0 * *max_area_rel);
}

TEST(Render, CentroidAndAreaMatchTheAnalyticEllipseNoiseOff) {
  double err, area;
  CentroidAndArea(Params(0.0, 0.0), "no blur", &err, &area);
  EXPECT_LT(err, 0.05);
  EXPECT_LT(area, 0.05);
}

TEST(Render, CentroidAndAreaMatchWithBlur) {
  double err, area;
  CentroidAndArea(Params(0.0, 0.7), "blur 0.7", &err, &area);
  EXPECT_LT(err, 0.05);
  EXPECT_LT(area, 0.05);
}

// Intensity-weighted centroid of a Lambert-shaded sphere on black: shading is symmetric about the projected
// centre, not the ellipse centre, so the plain intensity centroid is pulled towards the former; weights saturated
// at the ambient level (what a thresholding detector effectively uses) are not. Printed for the camera service.
TEST(Render, IntensityWeightedCentroidOfShadedSphere) {
  RendererParams params = Params(0.0, 0.0);
  params.background = Rgb8{0, 0, 0};
  Renderer renderer(params);
  cv::Mat image;
  double max_sat = 0.0, max_int = 0.0;
  for (const Case& c : Cases()) {
    Scene scene;
    scene.skin.enabled = false;
    const Vec3 p = AtPixel(c.u, c.v, c.z);
    AddSphere(&scene, p, c.r, kRed);
    renderer.Render(scene, 0, &image);
    camera::SphereImage truth;
    ASSERT_EQ(camera::ProjectSphere(renderer.camera(), p, c.r, &truth), camera::SphereStatus::kOk);
    const cv::Rect box = BlobBox(truth, 2);
    cv::Mat red(box.height, box.width, CV_32F), sat(box.height, box.width, CV_32F);
    const double ambient_level = 255.0 * params.lighting.ambient;
    for (int y = 0; y < box.height; ++y) {
      for (int x = 0; x < box.width; ++x) {
        const double v = image.at<cv::Vec3b>(box.y + y, box.x + x)[0];
        red.at<float>(y, x) = static_cast<float>(v);
        sat.at<float>(y, x) = static_cast<float>(std::min(1.0, v / ambient_level));
      }
    }
    const cv::Moments mi = cv::moments(red, false), ms = cv::moments(sat, false);
    const double ei = std::hypot(box.x + mi.m10 / mi.m00 - truth.centre_px.x(),
                                 box.y + mi.m01 / mi.m00 - truth.centre_px.y());
    const double es = std::hypot(box.x + ms.m10 / ms.m00 - truth.centre_px.x(),
                                 box.y + ms.m01 / ms.m00 - truth.centre_px.y());
    std::printf("[shaded] u %6.1f v %6.1f z %.2f r %.1f mm: intensity-weighted err %.4f px, saturated-weight err "
                "%.4f px\n", c.u, c.v, c.z, c.r * 1e3, ei, es);
    max_sat = std::max(max_sat, es);
    max_int = std::max(max_int, ei);
  }
  std::printf("[shaded] intensity-weighted centroid error max %.4f px, saturated-weight max %.4f px\n", max_int,
              max_sat);
  // Not a renderer error but the physics of shading: a bound, not the 0.05 px geometric one.
  EXPECT_LT(max_int, 0.1);
  EXPECT_LT(max_sat, 0.1);
}

TEST(Render, SphereBehindTheShaftIsHiddenInFrontIsVisible) {
  Renderer renderer(Params(0.0, 0.0));
  Scene base = SkinOnly();
  base.cylinders[0] = Cylinder{Vec3(-0.05, 0.0, 0.09), Vec3(0.05, 0.0, 0.09), 0.004, Rgb8{150, 150, 155}};
  base.num_cylinders = 1;
  cv::Mat without, image;
  renderer.Render(base, 0, &without);
  // The shaft itself is drawn: its centre pixel has the shaft's colour (shade 1 facing the light).
  EXPECT_EQ(without.at<cv::Vec3b>(240, 320)[1], 150);

  Scene behind = base;
  AddSphere(&behind, Vec3(0.001, 0.0005, 0.1), 0.001, kRed);
  const RenderStats stats = renderer.Render(behind, 0, &image);
  EXPECT_EQ(stats.spheres_drawn, 1);
  const double diff_behind = cv::norm(image, without, cv::NORM_L1);
  std::printf("sphere behind the shaft: L1 difference to the shaft alone %.0f (hidden)\n", diff_behind);
  EXPECT_EQ(diff_behind, 0.0);

  Scene front = base;
  const Vec3 p(0.001, 0.0005, 0.08);
  AddSphere(&front, p, 0.001, kRed);
  renderer.Render(front, 0, &image);
  camera::SphereImage truth;
  ASSERT_EQ(camera::ProjectSphere(renderer.camera(), p, 0.001, &truth), camera::SphereStatus::kOk);
  const Blob blob = MeasureBlob(image, without, 1, BlobBox(truth, 2));
  const double err = std::hypot(blob.cx - truth.centre_px.x(), blob.cy - truth.centre_px.y());
  std::printf("sphere in front of the shaft: centroid err %.4f px, area %.2f vs %.2f px2\n", err, blob.area,
              truth.area_px2);
  EXPECT_LT(err, 0.05);
  EXPECT_NEAR(blob.area / truth.area_px2, 1.0, 0.05);

  // Half behind: a sphere at the shaft's lower edge is partly hidden (by the shaft's silhouette).
  Scene half = base;
  AddSphere(&half, Vec3(0.0, 0.1 * std::tan(std::asin(0.004 / 0.09)), 0.1), 0.001, kRed);  // on the silhouette
  renderer.Render(half, 0, &image);
  camera::SphereImage truth_half;
  camera::ProjectSphere(renderer.camera(), half.spheres[0].centre_C_m, 0.001, &truth_half);
  const Blob half_blob = MeasureBlob(image, without, 1, BlobBox(truth_half, 2));
  std::printf("sphere at the shaft's edge: visible area %.2f of %.2f px2\n", half_blob.area, truth_half.area_px2);
  EXPECT_GT(half_blob.area, 0.2 * truth_half.area_px2);
  EXPECT_LT(half_blob.area, 0.8 * truth_half.area_px2);
}

TEST(Render, ShaftBelowTheSkinIsHidden) {
  Renderer renderer(Params(0.0, 0.0));
  Scene scene;
  scene.skin.centre_C_m = Vec3(0.0, 0.0, 0.1);
  scene.cylinders[0] = Cylinder{Vec3(-0.01, 0.0, 0.09), Vec3(0.01, 0.0, 0.11), 0.002, Rgb8{150, 150, 155}};
  scene.num_cylinders = 1;
  cv::Mat image, skin_only;
  renderer.Render(scene, 0, &image);
  Scene bare = scene;
  bare.num_cylinders = 0;
  renderer.Render(bare, 0, &skin_only);
  const camera::Intrinsics k = renderer.params().intrinsics;
  auto pixel_of = [&](const Vec3& p) {
    return cv::Point(static_cast<int>(std::lround(k.fx_px * p.x() / p.z() + k.cx_px)),
                     static_cast<int>(std::lround(k.fy_px * p.y() / p.z() + k.cy_px)));
  };
  const cv::Point in_air = pixel_of(Vec3(-0.006, 0.0, 0.094));
  const cv::Point below = pixel_of(Vec3(0.007, 0.0, 0.107));
  EXPECT_NE(image.at<cv::Vec3b>(in_air), skin_only.at<cv::Vec3b>(in_air));  // the shaft above the skin is seen
  EXPECT_EQ(image.at<cv::Vec3b>(below), skin_only.at<cv::Vec3b>(below));    // below the skin it is not
}

TEST(Render, DepthOrderOfOverlappingSpheres) {
  Renderer renderer(Params(0.0, 0.0));
  const Vec3 far_c(0.0, 0.0, 0.1), near_c(0.0008, 0.0003, 0.095);
  Scene a = SkinOnly();
  AddSphere(&a, near_c, 0.001, kGreen);
  AddSphere(&a, far_c, 0.001, kRed);
  Scene b = SkinOnly();
  AddSphere(&b, far_c, 0.001, kRed);
  AddSphere(&b, near_c, 0.001, kGreen);
  Scene near_only = SkinOnly();
  AddSphere(&near_only, near_c, 0.001, kGreen);
  cv::Mat img_a, img_b, img_near;
  renderer.Render(a, 0, &img_a);
  renderer.Render(b, 0, &img_b);
  renderer.Render(near_only, 0, &img_near);
  EXPECT_EQ(cv::norm(img_a, img_b, cv::NORM_L1), 0.0) << "the image must not depend on the order in the scene";
  // Where the near sphere covers a pixel fully, the far one changes nothing.
  camera::SphereImage near_img, far_img;
  camera::ProjectSphere(renderer.camera(), near_c, 0.001, &near_img);
  camera::ProjectSphere(renderer.camera(), far_c, 0.001, &far_img);
  int interior = 0, overlap_checked = 0, far_visible = 0;
  for (int y = 200; y < 280; ++y) {
    for (int x = 280; x < 360; ++x) {
      const Eigen::Vector2d dn = Eigen::Vector2d(x, y) - near_img.centre_px;
      const Eigen::Vector2d df = Eigen::Vector2d(x, y) - far_img.centre_px;
      const double qn = dn.dot(near_img.shape_px * dn), qf = df.dot(far_img.shape_px * df);
      if (qn < 0.8 * 0.8) {
        ++interior;
        if (qf < 1.0) ++overlap_checked;
        EXPECT_EQ(img_a.at<cv::Vec3b>(y, x), img_near.at<cv::Vec3b>(y, x));
      } else if (qn > 1.3 * 1.3 && qf < 0.8 * 0.8) {
        const cv::Vec3b p = img_a.at<cv::Vec3b>(y, x);
        if (p[0] > 80 && p[1] == 0) ++far_visible;  // the red sphere, where the green one does not cover it
      }
    }
  }
  std::printf("depth order: %d interior pixels of the near sphere (%d over the far one) unchanged; %d far pixels "
              "visible around it\n", interior, overlap_checked, far_visible);
  EXPECT_GT(overlap_checked, 50);
  EXPECT_GT(far_visible, 20);
}

TEST(Render, NoiseHasTheRequestedSigmaAndKeepsCentroidsSmall) {
  for (const double sigma : {2.5, 3.0}) {
    Renderer noisy(Params(sigma, 0.7, 11));
    Renderer clean(Params(0.0, 0.7, 11));
    const Scene scene = SkinOnly();
    cv::Mat a, b;
    clean.Render(scene, 0, &b);
    double sum = 0.0, sum2 = 0.0;
    long n = 0;
    for (std::uint64_t frame = 0; frame < 4; ++frame) {
      noisy.Render(scene, frame, &a);
      for (int y = 140; y < 340; ++y) {  // the skin is flat here
        for (int x = 220; x < 420; ++x) {
          for (int c = 0; c < 3; ++c) {
            const double d = double(a.at<cv::Vec3b>(y, x)[c]) - double(b.at<cv::Vec3b>(y, x)[c]);
            sum += d;
            sum2 += d * d;
            ++n;
          }
        }
      }
    }
    const double mean = sum / n;
    const double measured = std::sqrt(sum2 / n - mean * mean);
    std::printf("noise: requested sigma %.2f, measured %.4f grey levels (mean %+.4f) over %ld samples\n", sigma,
                measured, mean, n);
    EXPECT_NEAR(measured, sigma, 0.03 * sigma);
    EXPECT_NEAR(mean, 0.0, 0.02);
  }

  // Centroid error with docs/METHOD.md §Facts defaults (sigma 2.5, blur 0.7), over 8 frames per case.
  Renderer noisy(Params(2.5, 0.7, 3));
  Renderer clean(Params(0.0, 0.7, 3));
  cv::Mat background, image;
  clean.Render(SkinOnly(), 0, &background);
  double max_err = 0.0, sum_err2 = 0.0;
  int n = 0;
  for (const Case& c : Cases()) {
    if (c.r < 0.001) continue;
    Scene scene = SkinOnly();
    const Vec3 p = AtPixel(c.u, c.v, c.z);
    AddSphere(&scene, p, c.r, kRed);
    camera::SphereImage truth;
    camera::ProjectSphere(noisy.camera(), p, c.r, &truth);
    for (std::uint64_t frame = 0; frame < 8; ++frame) {
      noisy.Render(scene, frame, &image);
      const Blob blob = MeasureBlob(image, background, 1, BlobBox(truth, 2 + noisy.blur_radius_px()));
      const double err = std::hypot(blob.cx - truth.centre_px.x(), blob.cy - truth.centre_px.y());
      max_err = std::max(max_err, err);
      sum_err2 += err * err;
      ++n;
    }
  }
  std::printf("noise on (sigma 2.5, blur 0.7): centroid error over %d renders: RMS %.4f px, max %.4f px\n", n,
              std::sqrt(sum_err2 / n), max_err);
  EXPECT_LT(max_err, 0.15);
}

// The noise is one field per frame, added once to every pixel, whether the pixel shows the skin, a drawn
// primitive or the blur around one, and where the blur regions of primitives overlap: the noisy image minus the
// clean one is the same for a busy scene as for the bare skin (wherever nothing saturates).
TEST(Render, NoiseIsOneFieldAddedOnceWhateverCoversAPixel) {
  Scene busy = SkinOnly();
  busy.cylinders[0] = Cylinder{Vec3(0.0, 0.0, 0.12), Vec3(-0.03, -0.05, 0.0), 0.004, Rgb8{150, 150, 155}};
  busy.num_cylinders = 1;
  AddSphere(&busy, AtPixel(300, 200, 0.1), 0.001, kRed);
  AddSphere(&busy, AtPixel(306, 203, 0.1), 0.001, kGreen);  // overlaps the red one and its blur
  AddSphere(&busy, AtPixel(420, 330, 0.12), 0.0012, kEeBlue);
  AddSphere(&busy, AtPixel(5, 470, 0.1), 0.001, kRed);  // at the image's corner
  for (const double blur : {0.7, 0.0}) {
    SCOPED_TRACE(blur);
    Renderer noisy(Params(2.5, blur, 5)), clean(Params(0.0, blur, 5));
    cv::Mat n0, c0, n1, c1;
    noisy.Render(SkinOnly(), 3, &n0);
    clean.Render(SkinOnly(), 3, &c0);
    noisy.Render(busy, 3, &n1);
    clean.Render(busy, 3, &c1);
    long compared = 0, compared_drawn = 0, differ = 0;
    for (int y = 0; y < 480; ++y) {
      for (int x = 0; x < 640 * 3; ++x) {
        const int a0 = c0.ptr<std::uint8_t>(y)[x], a1 = c1.ptr<std::uint8_t>(y)[x];
        if (a0 < 40 || a0 > 215 || a1 < 40 || a1 > 215) continue;
        const int d0 = n0.ptr<std::uint8_t>(y)[x] - a0, d1 = n1.ptr<std::uint8_t>(y)[x] - a1;
        ++compared;
        if (a0 != a1) ++compared_drawn;
        if (d0 != d1) ++differ;
      }
    }
    std::printf("noise field (blur %.1f): %ld bytes compared, %ld of them drawn or blurred, %ld differ\n", blur,
                compared, compared_drawn, differ);
    EXPECT_EQ(differ, 0);
    EXPECT_GT(compared_drawn, 1000);
  }
}

// A frame rendered as two row bands (Renderer::RenderRows), or by ParallelRenderer on two threads, has the bytes of
// the frame rendered whole: with and without blur and noise, the widest blur, and cuts at the image's edges and
// through the primitives (the tool crosses the middle row, spheres straddle the cut).
TEST(Render, RowBandsAndTheParallelRendererGiveTheFullFrameExactly) {
  Scene busy = SkinOnly();
  busy.cylinders[0] = Cylinder{Vec3(0.0, 0.0, 0.12), Vec3(-0.03, -0.05, 0.0), 0.004, Rgb8{150, 150, 155}};
  busy.num_cylinders = 1;
  for (int i = 0; i < 12; ++i) AddSphere(&busy, AtPixel(200 + 25 * i, 228 + 2 * i, 0.1), 0.001, i % 2 ? kRed : kEeBlue);
  AddSphere(&busy, AtPixel(3, 2, 0.1), 0.001, kGreen);
  for (const auto& [noise, blur] : std::vector<std::pair<double, double>>{{2.5, 0.7}, {0.0, 0.0}, {2.5, 0.0},
                                                                          {0.0, 0.7}, {2.5, 3.0}}) {
    SCOPED_TRACE(testing::Message() << "noise " << noise << " blur " << blur);
    const RendererParams p = Params(noise, blur, 21);
    Renderer whole(p), a(p), b(p);
    ParallelRenderer parallel(p);
    cv::Mat expected, banded(480, 640, CV_8UC3), par;
    for (std::uint64_t frame = 0; frame < 4; ++frame) {
      busy.spheres[0].centre_C_m.x() += 3e-4;
      whole.Render(busy, frame, &expected);
      for (const int cut : {1, 100, 239, 240, 241, 479}) {
        banded.setTo(cv::Scalar(7, 77, 177));
        a.RenderRows(busy, frame, 0, cut, &banded);
        b.RenderRows(busy, frame, cut, 480, &banded);
        EXPECT_EQ(cv::norm(expected, banded, cv::NORM_INF), 0.0) << "frame " << frame << ", cut at row " << cut;
      }
      parallel.Render(busy, frame, &par);
      EXPECT_EQ(cv::norm(expected, par, cv::NORM_INF), 0.0) << "parallel, frame " << frame;
    }
  }
}

TEST(Render, DeterministicWithAFixedSeed) {
  Scene scene = SkinOnly();
  AddSphere(&scene, Vec3(0.003, -0.002, 0.1), 0.001, kEeBlue);
  Renderer r1(Params(2.5, 0.7, 42)), r2(Params(2.5, 0.7, 42)), r3(Params(2.5, 0.7, 43));
  cv::Mat a, b, c, d;
  r1.Render(scene, 5, &a);
  r2.Render(scene, 9, &b);  // a different history does not matter
  r2.Render(scene, 5, &b);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_L1), 0.0);
  r1.Render(scene, 6, &c);
  const double frame_diff = cv::norm(a, c, cv::NORM_L1);
  r3.Render(scene, 5, &d);
  const double seed_diff = cv::norm(a, d, cv::NORM_L1);
  std::printf("determinism: same seed and frame identical; frame 5 vs 6 L1 %.0f, seed 42 vs 43 L1 %.0f\n",
              frame_diff, seed_diff);
  EXPECT_GT(frame_diff, 0.0);
  EXPECT_GT(seed_diff, 0.0);
}

TEST(Render, PerFramePathAllocatesNothing) {
  Renderer renderer(Params(2.5, 0.7));
  Scene scene = SkinOnly();
  scene.cylinders[0] = Cylinder{Vec3(0.0, 0.0, 0.12), Vec3(-0.03, -0.05, 0.0), 0.004, Rgb8{150, 150, 155}};
  scene.num_cylinders = 1;
  for (int i = 0; i < 24; ++i) AddSphere(&scene, Vec3(0.002 * i - 0.02, 0.01, 0.15), 0.001, kRed);
  cv::Mat image(480, 640, CV_8UC3);
  renderer.Render(scene, 0, &image);
  const long before = g_allocations.load();
  for (std::uint64_t f = 1; f <= 10; ++f) {
    scene.spheres[0].centre_C_m.x() += 1e-4;
    scene.skin.centre_C_m.z() += 1e-4;  // forces the background to be recomputed too
    renderer.Render(scene, f, &image);
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
  // Nor does the parallel renderer's (both threads: the counter is global).
  ParallelRenderer parallel(Params(2.5, 0.7));
  parallel.Render(scene, 0, &image);
  const long before_parallel = g_allocations.load();
  for (std::uint64_t f = 1; f <= 10; ++f) {
    scene.spheres[0].centre_C_m.x() += 1e-4;
    parallel.Render(scene, f, &image);
  }
  EXPECT_EQ(g_allocations.load() - before_parallel, 0);
}

TEST(Render, InvalidPrimitivesAreSkippedAndCounted) {
  Renderer renderer(Params(0.0, 0.0));
  Scene scene = SkinOnly();
  AddSphere(&scene, Vec3(NAN, 0.0, 0.1), 0.001, kRed);
  AddSphere(&scene, Vec3(0.0, 0.0, 0.1), -0.001, kRed);
  AddSphere(&scene, Vec3(0.0, 0.0, -0.1), 0.001, kRed);  // behind the camera
  AddSphere(&scene, Vec3(1.0, 0.0, 0.1), 0.001, kRed);   // outside the image
  AddSphere(&scene, Vec3(0.0, 0.0, 0.1), 0.001, kRed);
  scene.cylinders[0] = Cylinder{Vec3(0.0, 0.0, 0.1), Vec3(0.0, 0.0, 0.1), 0.004, Rgb8{}};
  scene.cylinders[1] = Cylinder{Vec3(0.0, 0.0, -0.1), Vec3(0.0, 0.01, -0.2), 0.004, Rgb8{}};
  scene.num_cylinders = 2;
  cv::Mat image;
  const RenderStats stats = renderer.Render(scene, 0, &image);
  EXPECT_EQ(stats.spheres_invalid, 2);
  EXPECT_EQ(stats.spheres_culled, 2);
  EXPECT_EQ(stats.spheres_drawn, 1);
  EXPECT_EQ(stats.cylinders_invalid, 1);
  EXPECT_EQ(stats.cylinders_culled, 1);
  EXPECT_FALSE(stats.ok());
  Scene bad_skin = SkinOnly();
  bad_skin.skin.normal_C = Vec3::Zero();
  EXPECT_TRUE(renderer.Render(bad_skin, 0, &image).skin_invalid);
  EXPECT_EQ(image.at<cv::Vec3b>(240, 320), (cv::Vec3b(25, 20, 20)));
}

TEST(Render, ParametersAreValidatedAtConstruction) {
  auto expect_throw = [](const RendererParams& p, const std::string& field) {
    try {
      Renderer r(p);
      ADD_FAILURE() << "no throw for " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
      std::printf("rejected: %s\n", e.what());
    }
  };
  RendererParams p = Params(2.5, 0.7);
  p.lighting.ambient = 1.5;
  expect_throw(p, "lighting.ambient");
  p = Params(2.5, 0.7);
  p.lighting.diffuse = 0.9;
  expect_throw(p, "lighting.ambient + lighting.diffuse");
  expect_throw(Params(30.0, 0.7), "noise.noise_sigma_grey");
  expect_throw(Params(2.5, -1.0), "noise.blur_sigma_px");
  p = Params(2.5, 0.7);
  p.intrinsics.fx_px = -1.0;
  expect_throw(p, "fx");
}

}  // namespace
}  // namespace hfv::render
