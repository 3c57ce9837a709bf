// The endoscope image renderer of hfv-sim: draws the simulated scene (skin, instrument shaft and wrist, landmark
// spheres) from geometry handed to it, with image blur and sensor noise. It does not depend on Bullet.
//
// Frames and units: every position and direction is in the camera frame C (OpenCV optical: z forward, x right,
// y down) in metres; pixels are absolute (u, v), the top-left pixel's centre at (0, 0) (camera/pinhole.hpp).
// Colours are 8-bit linear RGB; the output image is CV_8UC3 in R, G, B order (not OpenCV's usual BGR).
//
// Drawn in this order:
// 1. The skin (SkinPlane, Lambert shaded; elsewhere the background colour). Its image and per-pixel depth are
//    cached and recomputed only when the skin in C changes (the camera or the skin moved; the cost:
//    docs/PERFORMANCE.md, "Curved skin").
// 2. Capped cylinders (shaft, wrist), ray-cast at each pixel centre (hard edges); the nearest wins, and a pixel
//    is hidden where the skin is nearer. A cylinder that reaches the camera's plane is drawn only where it is more
//    than about (radius + 1 mm) in front.
// 3. Spheres, far to near: each the exact perspective ellipse (camera::ProjectSphere) with a 1 px linear
//    coverage ramp on its edge, so that the coverage-weighted centroid is the ellipse centre and the summed
//    coverage its area; Lambert shaded; hidden where a cylinder is nearer; never clipped by the skin (the caller
//    places a skin landmark at surface point + radius * normal).
// 4. Separable Gaussian blur (radius ceil(2.5 sigma), edges replicated), additive Gaussian noise, saturation.
// Ray casting, coverage and shading run in single precision (depth resolution about 1e-8 m at 0.1 m); a sphere's
// ellipse is computed in double precision and its pixels are evaluated relative to its centre.
//
// Noise: within a frame i.i.d. across pixels and channels with the requested sigma, but not fresh: frame n adds
// two fixed tables of rounded Gaussian values drawn at construction, at offsets hashed from (seed, n), so two
// frames share a component only when an offset repeats. The same (seed, frame index, scene) always gives the same
// image, whatever was rendered before.
//
// Real-time safety: the constructor validates the parameters and throws std::invalid_argument naming the field,
// its value and what was expected; it allocates every buffer. Render() never throws and allocates nothing, except
// that it sizes the caller's cv::Mat on the first call if that Mat is not already height x width CV_8UC3
// (pass a preallocated Mat to avoid even that). A Renderer is not thread-safe: use one per thread.
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"

namespace hfv::render {

struct Rgb8 {
  std::uint8_t r = 0;
  std::uint8_t g = 0;
  std::uint8_t b = 0;
};
inline bool operator==(const Rgb8& a, const Rgb8& b) { return a.r == b.r && a.g == b.g && a.b == b.b; }
inline bool operator!=(const Rgb8& a, const Rgb8& b) { return !(a == b); }

/// A curved skin, as the caller's ray caster in C: the first hit of the ray t * dir_C from the camera centre
/// (dir_C = (x, y, 1) for the pixel, so t is the depth z_C), t > 0, with the outward unit normal there; false
/// if the ray misses the skin. Called once per pixel when the background is (re)computed, never per frame.
class SkinShape {
 public:
  virtual ~SkinShape() = default;
  virtual bool Hit(const frames::Vec3& dir_C, double* t, frames::Vec3* normal_C) const = 0;
};

/// The skin: the rectangle of the plane through centre_C_m with normal normal_C, with sides along axis_u_C and
/// normal_C x axis_u_C of half-lengths half_size_u_m, half_size_v_m. normal_C and axis_u_C need not be unit (they
/// are normalised; axis_u_C is orthogonalised against the normal) but must not be zero or parallel.
/// With `shape` set, the skin is that surface instead (the plane's fields are then only validated); the shape
/// must outlive the frames rendered with it and not change while it is set (the background is cached by the
/// pointer).
struct SkinPlane {
  bool enabled = true;
  frames::Vec3 centre_C_m = frames::Vec3(0.0, 0.0, 0.1);
  frames::Vec3 normal_C = frames::Vec3(0.0, 0.0, -1.0);  // the side facing the camera
  frames::Vec3 axis_u_C = frames::Vec3(1.0, 0.0, 0.0);
  double half_size_u_m = 0.1;
  double half_size_v_m = 0.1;
  Rgb8 colour{205, 150, 135};
  const SkinShape* shape = nullptr;
};
bool operator==(const SkinPlane& a, const SkinPlane& b);

/// A solid cylinder with flat caps from end_a_C_m to end_b_C_m [m], radius_m > 0. The camera must be outside it.
struct Cylinder {
  frames::Vec3 end_a_C_m = frames::Vec3::Zero();
  frames::Vec3 end_b_C_m = frames::Vec3::Zero();
  double radius_m = 0.0;
  Rgb8 colour{150, 150, 155};
};

/// A landmark sphere, centre [m] in C, radius_m > 0 (landmarks: <= 1 mm, docs/METHOD.md §Facts). The caller picks the colour
/// (pending, target red, done green, end-effector colour). A sphere not entirely in front of the camera (centre z
/// <= radius) is not drawn.
struct Sphere {
  frames::Vec3 centre_C_m = frames::Vec3::Zero();
  double radius_m = 0.0;
  Rgb8 colour{255, 255, 255};
};

constexpr int kMaxCylinders = 8;
constexpr int kMaxSpheres = 64;

/// One frame's scene, fixed capacity (no allocation). Only the first num_cylinders / num_spheres entries are used.
struct Scene {
  SkinPlane skin;
  std::array<Cylinder, kMaxCylinders> cylinders{};
  int num_cylinders = 0;
  std::array<Sphere, kMaxSpheres> spheres{};
  int num_spheres = 0;
};

/// Point light without fall-off; shade = ambient + diffuse * max(0, n . l) multiplies a surface's colour.
struct Lighting {
  frames::Vec3 light_C_m = frames::Vec3::Zero();  // at the camera centre by default (an endoscope's light guide)
  double ambient = 0.4;                           // [0, 1]
  double diffuse = 0.6;                           // [0, 1], ambient + diffuse <= 1 (no colour saturates)
};

/// Image degradation (docs/METHOD.md §Facts defaults). 0 switches either effect off.
struct ImageNoise {
  double noise_sigma_grey = 2.5;  // standard deviation of the additive Gaussian noise [grey levels]: 0 or [0.5, 20]
  double blur_sigma_px = 0.7;     // standard deviation of the Gaussian blur [px]: 0 or [0.2, 3]
  std::uint64_t seed = 1;         // seeds the noise tables and the per-frame offsets
};

struct RendererParams {
  camera::Intrinsics intrinsics = camera::DefaultIntrinsics();
  Lighting lighting;
  ImageNoise noise;
  Rgb8 background{25, 20, 20};  // where no skin is seen
};

/// Throws std::invalid_argument naming the field, its value and what was expected.
void ValidateRendererParams(const RendererParams& p);

/// What a frame drew. Primitives with non-finite or invalid values are skipped and counted, never thrown on.
struct RenderStats {
  int spheres_drawn = 0;     // at least one pixel inside the image
  int spheres_culled = 0;    // behind the camera, or entirely outside the image
  int spheres_invalid = 0;   // non-finite or radius <= 0
  int cylinders_drawn = 0;
  int cylinders_culled = 0;
  int cylinders_invalid = 0;  // non-finite, radius <= 0 or zero length
  bool skin_invalid = false;  // non-finite or degenerate skin: the background colour is drawn instead
  bool background_recomputed = false;
  bool ok() const { return spheres_invalid == 0 && cylinders_invalid == 0 && !skin_invalid; }
};

namespace detail {
struct Span {  // pixels x0..x1 of one row (inclusive); empty when x1 < x0
  int x0, x1;
};
struct CylinderGeom;    // one cylinder's ray-casting constants and outline (render.cpp)
struct FrameCylinders;  // every cylinder of a frame
struct FrameRows;       // the rows, rays, light and row buffers the drawing stages of a frame share
}  // namespace detail

class Renderer {
 public:
  /// Validates `params` (ValidateRendererParams) and allocates all buffers and noise tables.
  explicit Renderer(const RendererParams& params);
  /// The same, sharing the noise tables of `share_noise_of` (read-only once made; 3.7 MB at 640 x 480) when it
  /// made them for the same seed, sigma and image size.
  Renderer(const RendererParams& params, const Renderer& share_noise_of);

  /// Renders `scene` as frame `frame_index` (selects the noise) into *image_rgb8 (height x width CV_8UC3, RGB).
  /// Real-time safe (see the file comment).
  RenderStats Render(const Scene& scene, std::uint64_t frame_index, cv::Mat* image_rgb8) {
    return RenderRows(scene, frame_index, 0, height_, image_rgb8);
  }
  /// Renders only rows [row_begin, row_end) of the frame into *image_rgb8 (which must already be height x width
  /// CV_8UC3), the same bytes as Render gives there; the other rows are left as they are. Two renderers with
  /// the same params on two threads can so render one frame together (ParallelRenderer). The stats count what
  /// touched the rows drawn (rows within the blur's reach of the band).
  RenderStats RenderRows(const Scene& scene, std::uint64_t frame_index, int row_begin, int row_end,
                         cv::Mat* image_rgb8);

  const RendererParams& params() const { return params_; }
  const camera::PinholeCamera& camera() const { return camera_; }
  /// Radius of the blur kernel [px] (0 when the blur is off).
  int blur_radius_px() const { return blur_radius_; }

 private:
  using Span = detail::Span;
  struct NoiseTables {  // int8, each 2 x frame bytes long; the random seed and sigma they were made for
    std::uint64_t seed = 0;
    double sigma = 0.0;
    std::vector<std::int8_t> a, b;
  };
  Renderer(const RendererParams& params, std::shared_ptr<const NoiseTables> shared_noise);
  struct Region {  // rows row0..row1, spans in span_buffer_[offset + (y - row0)]
    int row0 = 0, row1 = -1;
    int offset = 0;
  };

  void ComputeBackground(const SkinPlane& skin, bool skin_valid);
  bool PrepareSkin(const SkinPlane& skin);

  // The stages of RenderRows (see the file comment), in order. None allocates or throws.
  /// 1. Validates the scene's skin (stats->skin_invalid) and recomputes the cached background if the skin
  /// changed; true when it did.
  bool UpdateBackground(const Scene& scene, RenderStats* stats);
  /// 2a. The outline of cylinder `index` (its ray constants already in *g): its spans into span_buffer_, its
  /// rows and box into *g. False when no part of it is in front of the camera inside the image (culled).
  bool CylinderOutline(const Cylinder& in, int index, detail::CylinderGeom* g);
  /// 2b. Draws the outlined cylinders' pixels of rows f.draw0..f.draw1 into work_, each a region.
  void DrawCylinders(const Scene& scene, const detail::FrameCylinders& cyl, const detail::FrameRows& f,
                     RenderStats* stats);
  /// 3a. The valid spheres in front of the camera into order_, far to near; returns their count.
  int SortSpheres(const Scene& scene, RenderStats* stats);
  /// 3b. Draws sphere `sph`, the order_index-th far to near, into work_ (rows f.draw0..f.draw1), a region.
  void DrawSphere(const Sphere& sph, int order_index, const detail::FrameCylinders& cyl, const detail::FrameRows& f,
                  RenderStats* stats);
  /// 4. Output rows band0..band1 of *image_rgb8: the (blurred) background and the blurred regions, with the
  /// frame's noise; then restores work_ to the background.
  void BlurAndNoise(std::uint64_t frame_index, int band0, int band1, cv::Mat* image_rgb8);
  /// This frame's noise: the int8 tables from the frame's offsets, indexed by the byte's offset in the image.
  struct FrameNoise {
    const std::int8_t* a = nullptr;
    const std::int8_t* b = nullptr;
  };
  FrameNoise NoiseOf(std::uint64_t frame_index) const;
  void AddNoiseToSpan(const FrameNoise& noise, int y, int x0, int x1, cv::Mat* out) const;
  /// Blurs the pixels around one drawn region into output rows out_row0..out_row1 of `out`, adding their noise
  /// when `noise` is given.
  void BlurRegion(const Region& region, const FrameNoise* noise, int out_row0, int out_row1, cv::Mat* out);
  void RestoreRegion(const Region& region);

  RendererParams params_;
  camera::PinholeCamera camera_;
  int width_ = 0;
  int height_ = 0;

  // Background cache: the skin it was computed for.
  bool have_background_ = false;
  bool cached_skin_valid_ = false;
  SkinPlane cached_skin_;
  cv::Mat background_;       // unblurred skin image (RGB8)
  cv::Mat background_blur_;  // blurred skin image (== background_ when the blur is off)
  cv::Mat work_;             // background_ plus this frame's primitives (unblurred); restored after each frame
  std::vector<float> skin_depth_;  // width x height: the skin's depth t at each pixel centre, +inf where none

  // Skin plane of the current frame (normalised), for clipping cylinders.
  bool skin_active_ = false;
  frames::Vec3 skin_point_ = frames::Vec3::Zero();
  frames::Vec3 skin_normal_ = frames::Vec3::Zero();
  frames::Vec3 skin_u_ = frames::Vec3::Zero();
  frames::Vec3 skin_v_ = frames::Vec3::Zero();

  // Per-frame workspace.
  std::vector<Span> span_buffer_;  // (kMaxCylinders + kMaxSpheres + 1) * height spans
  std::vector<Span> out_spans_;    // height: blur output spans of one region
  std::vector<Span> h_spans_;      // height: horizontal-pass spans of one region
  std::array<Region, kMaxCylinders + kMaxSpheres + 1> regions_{};
  int num_regions_ = 0;
  std::array<int, kMaxSpheres> order_{};
  std::array<double, kMaxSpheres> distance_{};
  cv::Mat hblur_;                   // CV_32FC3 horizontal pass
  std::vector<float> row_scratch_;  // one padded row (float RGB)
  std::vector<float> kernel_;       // 2 R + 1 normalised Gaussian taps
  std::vector<float> row_buffer_;   // 11 rows of width floats: per-row ray-casting results
  int blur_radius_ = 0;

  std::shared_ptr<const NoiseTables> noise_;  // null when the noise is off
};

/// One frame rendered by two Renderers with the same params on two threads: a worker thread renders the top rows
/// while the caller renders the rest (Renderer::RenderRows), then Render returns; the bytes are those of
/// Renderer::Render. The cut between the two starts at the middle row and moves, frame by frame, to where both
/// take the same time. The worker lives as long as the object and inherits the creating thread's
/// scheduling (worker_handle() to change it). Stats: invalid and culled counts as Renderer's; drawn counts the
/// larger of the two halves'.
/// One caller at a time.
class ParallelRenderer {
 public:
  explicit ParallelRenderer(const RendererParams& params);
  ~ParallelRenderer();
  ParallelRenderer(const ParallelRenderer&) = delete;
  ParallelRenderer& operator=(const ParallelRenderer&) = delete;

  RenderStats Render(const Scene& scene, std::uint64_t frame_index, cv::Mat* image_rgb8);
  const Renderer& renderer() const { return bottom_; }
  /// The worker thread, e.g. to change its scheduling.
  std::thread::native_handle_type worker_handle() { return worker_.native_handle(); }

 private:
  void Work();

  Renderer top_, bottom_;
  int split_;  // the first row of the caller's half; moved each frame towards equal times
  std::mutex mutex_;
  std::condition_variable cv_;
  const Scene* scene_ = nullptr;  // the job, under mutex_
  std::uint64_t frame_ = 0;
  cv::Mat* image_ = nullptr;
  std::chrono::steady_clock::time_point requested_;
  bool job_ = false, done_ = false, stop_ = false;
  RenderStats top_stats_;  // the worker's result, under mutex_
  double top_s_ = 0.0;
  std::thread worker_;  // last: started once the members above exist
};

}  // namespace hfv::render
