// Render time of a typical hfv-sim frame: skin filling the view at 0.1 m, a tilted shaft and wrist (about 7 % of the image), 4
// end-effector landmarks and 5 skin quartets (20 landmarks). Label `bench` (not in the default ctest run).
#include <benchmark/benchmark.h>

#include <cmath>

#include "render/render.hpp"
#include "surface/surface.hpp"

namespace {

using hfv::frames::Vec3;
using hfv::render::Cylinder;
using hfv::render::ParallelRenderer;
using hfv::render::Renderer;
using hfv::render::RendererParams;
using hfv::render::Rgb8;
using hfv::render::Scene;
using hfv::render::Sphere;

// Irregular quadrilateral about 12 mm across (docs/METHOD.md §Facts), in its own plane [m].
const double kQuad[4][2] = {{-0.0050, -0.0040}, {0.0062, -0.0051}, {0.0041, 0.0052}, {-0.0060, 0.0031}};

// dz shifts the whole scene along the optical axis (dz = -0.05 m: the 0.05 m end of the working distance, where the
// tool covers about four times as many pixels).
Scene TypicalScene(double dz = 0.0) {
  Scene s;
  s.skin.centre_C_m = Vec3(0.0, 0.0, 0.1);
  s.skin.normal_C = Vec3(0.0, 0.0, -1.0);
  s.skin.half_size_u_m = 0.1;
  s.skin.half_size_v_m = 0.1;
  const double r = 0.0008;
  for (int q = 0; q < 5; ++q) {  // skin quartets along a suture line, resting on the skin
    const double x0 = -0.028 + 0.014 * q;
    for (int i = 0; i < 4; ++i) {
      const Rgb8 colour = q == 0 ? Rgb8{0, 200, 0} : (q == 1 ? Rgb8{230, 0, 0} : Rgb8{230, 200, 0});
      s.spheres[s.num_spheres++] = Sphere{Vec3(x0 + kQuad[i][0], 0.012 + kQuad[i][1], 0.1 - r), r, colour};
    }
  }
  // Tool: tip near the skin, axis (out of the tip) tilted; shaft towards the camera and off the image.
  const Vec3 tip(0.004, -0.006, 0.0995);
  const Vec3 axis = Vec3(0.25, 0.35, 1.0).normalized();
  const Vec3 up = -axis;
  const Vec3 e1 = axis.unitOrthogonal(), e2 = axis.cross(e1);
  s.cylinders[0] = Cylinder{tip + 0.001 * up, tip + 0.014 * up, 0.0028, Rgb8{120, 120, 128}};  // wrist
  s.cylinders[1] = Cylinder{tip + 0.014 * up, tip + 0.40 * up, 0.004, Rgb8{160, 160, 168}};    // shaft
  s.num_cylinders = 2;
  for (int i = 0; i < 4; ++i) {  // end-effector plate 6 mm above the tip
    s.spheres[s.num_spheres++] =
        Sphere{tip + 0.006 * up + kQuad[i][0] * e1 + kQuad[i][1] * e2, r, Rgb8{30, 60, 255}};
  }
  s.skin.centre_C_m.z() += dz;
  for (int i = 0; i < s.num_spheres; ++i) s.spheres[i].centre_C_m.z() += dz;
  for (int i = 0; i < s.num_cylinders; ++i) {
    s.cylinders[i].end_a_C_m.z() += dz;
    s.cylinders[i].end_b_C_m.z() += dz;
  }
  return s;
}

void BM_Render(benchmark::State& state, double noise_sigma, double blur_sigma, bool move_camera, double dz = 0.0) {
  RendererParams p;
  p.noise.noise_sigma_grey = noise_sigma;
  p.noise.blur_sigma_px = blur_sigma;
  Renderer renderer(p);
  Scene scene = TypicalScene(dz);
  cv::Mat image(p.intrinsics.height_px, p.intrinsics.width_px, CV_8UC3);
  std::uint64_t frame = 0;
  renderer.Render(scene, frame++, &image);
  for (auto _ : state) {
    scene.spheres[20].centre_C_m.x() += 1e-7;  // the tool moves a little
    if (move_camera) scene.skin.centre_C_m.z() += 1e-7;
    const auto stats = renderer.Render(scene, frame++, &image);
    benchmark::DoNotOptimize(stats);
    benchmark::DoNotOptimize(image.data);
  }
}

// The same frame on two threads (ParallelRenderer: the caller and a worker, one half of the rows each), as hfv-sim
// renders it; real time per frame (the CPU time of the worker is not counted by the benchmark's CPU column).
void BM_ParallelRender(benchmark::State& state) {
  RendererParams p;
  ParallelRenderer renderer(p);
  Scene scene = TypicalScene();
  cv::Mat image(p.intrinsics.height_px, p.intrinsics.width_px, CV_8UC3);
  std::uint64_t frame = 0;
  renderer.Render(scene, frame++, &image);
  for (auto _ : state) {
    scene.spheres[20].centre_C_m.x() += 1e-7;
    const auto stats = renderer.Render(scene, frame++, &image);
    benchmark::DoNotOptimize(stats);
    benchmark::DoNotOptimize(image.data);
  }
}
BENCHMARK(BM_ParallelRender)->Unit(benchmark::kMicrosecond)->UseRealTime();

BENCHMARK_CAPTURE(BM_Render, noise_on_static_camera, 2.5, 0.7, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Render, noise_off_static_camera, 0.0, 0.0, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Render, noise_only_no_blur, 2.5, 0.0, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Render, blur_only_no_noise, 0.0, 0.7, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Render, noise_on_static_camera_at_5cm, 2.5, 0.7, false, -0.05)->Unit(benchmark::kMicrosecond);
// The camera (or the skin) moves every frame: the skin background is recomputed and re-blurred each time.
BENCHMARK_CAPTURE(BM_Render, noise_on_moving_camera, 2.5, 0.7, true)->Unit(benchmark::kMicrosecond);

}  // namespace

// A curved skin's background: the skin is ray-cast at every pixel whenever its background is computed, which
// hfv-sim does once (a still camera). Two equal shapes taken in turn make every frame compute it, so a frame here
// is that one-time cost plus a frame's own; compare noise_on_moving_camera (the flat skin's recomputed background).
class SurfaceShape : public hfv::render::SkinShape {
 public:
  explicit SurfaceShape(const hfv::surface::SurfaceParameters& p) : surface_(p) {}
  bool Hit(const Vec3& dir_C, double* t, Vec3* normal_C) const override {
    // W: the camera 0.1 m above the surface's reference, looking straight down (x_C = x_W, y_C = -y_W).
    const Eigen::Matrix3d R_WC = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
    Vec3 n_W;
    if (!surface_.Raycast(Vec3(0.0, 0.0, 0.1), R_WC * dir_C, 1e-4, 1.0, t, &n_W)) return false;
    *normal_C = R_WC.transpose() * n_W;
    return true;
  }

 private:
  hfv::surface::Surface surface_;
};

void BM_CurvedSkinBackground(benchmark::State& state, bool bumps) {
  hfv::surface::SurfaceParameters sp;
  if (bumps) {
    sp.shape = hfv::surface::Shape::kHeightField;
    sp.num_bumps = 3;
    sp.bumps[0] = {-0.0225, 0.004, 0.004, 0.015};
    sp.bumps[1] = {0.0075, -0.003, -0.003, 0.016};
    sp.bumps[2] = {0.0225, 0.002, 0.005, 0.018};
  } else {
    sp.shape = hfv::surface::Shape::kCylinder;
    sp.radius_m = 0.06;
  }
  const SurfaceShape a(sp), b(sp);
  RendererParams p;
  p.noise.noise_sigma_grey = 2.5;
  p.noise.blur_sigma_px = 0.7;
  Renderer renderer(p);
  Scene scene = TypicalScene(0.0);
  cv::Mat image(p.intrinsics.height_px, p.intrinsics.width_px, CV_8UC3);
  std::uint64_t frame = 0;
  for (auto _ : state) {
    scene.skin.shape = frame % 2 == 0 ? &a : &b;
    const auto stats = renderer.Render(scene, frame++, &image);
    benchmark::DoNotOptimize(stats);
    benchmark::DoNotOptimize(image.data);
  }
}
BENCHMARK_CAPTURE(BM_CurvedSkinBackground, cylinder_r60, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_CurvedSkinBackground, three_bumps, true)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
