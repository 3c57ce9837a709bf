// Landmark blob detection in the endoscope image: colour segmentation against the configured landmark colours,
// connected components on a subsampled screen, sub-pixel centroids from coverage-weighted moments at full
// resolution, and a shape check that rejects blobs that are not a whole sphere image (cut by an occluder or the
// image border, or merged with a neighbour).
//
// Image: CV_8UC3 in R, G, B channel order (what hfv-sim renders and sends on ECM/image_raw). Pixels are absolute
// (the top-left pixel's centre is (0, 0)), as in camera/pinhole.hpp.
//
// Colour rule (shading- and noise-robust, no hue wrap-around). A landmark of colour C = (Cr, Cg, Cb), M = max(C),
// is shaded by s in [min_shade, 1] (Lambert with ambient light; s = min_shade on the silhouette, where the light
// at the camera grazes the sphere).
// - Classification: its "high" channels are those with C_ch >= M / 2, the others "low". For a pixel p the shade
//   estimate is s = min over high channels of p_ch / C_ch and the class response is
//       f(p) = M s - k max over low channels (p_ch - s C_ch),   (k per class, BlobParams::skin_level)
//   positively homogeneous (a darker pixel of the same chromaticity scales f, never changes its sign): the class
//   colour gives M s, the skin, the grey shaft, the dark background and the other classes give f <= 0 (checked
//   for the configured colours at construction, against the distractor colours passed in). The screen and the
//   gate against other classes use this.
// - Coverage weight, WeightRule::kResponse (default): w = clamp((f - t0) / (t1 - t0), 0, 1) with t0 = low_level M
//   and t1 = high_level min_shade M: 1 inside the sphere whatever its shading, 0 on the background (t0 is many
//   noise sigmas above its response), fractional on the rim. Because the skin's response is strongly negative,
//   w rises from 0 to 1 over a narrow band of coverage (~0.75-0.8): robust to noise, but the rim is close to a
//   binary mask and the centroid has a pixelisation error (measured in vision_test).
// - Coverage weight, WeightRule::kMixture (experimental): a pixel near a blob is a mixture p = x C + y D of the landmark's colour and one partner D
//   (a distractor: skin, shaft or background; or another class's colour where spheres overlap), each at its own
//   unknown shade. (x, y) is solved by least squares for every
//   partner and the best fitting one kept; the weight is w = clamp(x / min_shade, 0, 1). On the rim, where
//   the landmark's shade is min_shade, w is the pixel's coverage, linear in it whatever lies behind (so the
//   anti-aliased, blurred rim gives the exact area moments, and the weighted centroid is the ellipse centre of
//   camera::ProjectSphere, not the projection of the sphere's centre); inside, w saturates at 1 (shading, which is
//   symmetric about the projected centre, does not bias the centroid). Pixels that classify as
//   another landmark class (f of that class above its t0) get w = 0. Below a dead zone w is 0 and above it
//   rescaled linearly (8-bit rounding of the shaded skin leaves coherent offsets of ~0.01 that would otherwise bias it), and a
//   pixel that another class's colour mixed with a distractor explains clearly better gets w = 0 (the rim of a
//   touching sphere of another colour).
//
// Pipeline per frame:
// 1. Screen: every `subsample`-th pixel of every `subsample`-th row is classified (argmax f above t1 + the
//    screen margin): only blob cores are found here.
// 2. 8-connected components of equal class on the screen (a preallocated stack; no OpenCV allocation).
// 3. Per component: a full-resolution window (its box plus a margin for blur and the rim), weights w, moments up
//    to order 3. Rejected (Blob::complete = false) when the weight reaches the image border or the window's edge
//    (cut by the border, or larger than its core suggests), when its second moments, whitened by the shape a whole
//    sphere has at that centroid (stretched by 1 / cos(theta) radially), are anisotropic enough to imply a centroid
//    shift above max_shape_error_px (a sphere cut by the shaft or by a nearer sphere), or when its area is
//    implausible. Measured on vision_test's 1000 random poses: whole blobs <= 0.22 px, cut blobs more than
//    0.5 px off >= 0.34 px.
//
// Real-time: Detect() allocates nothing once constructed (fixed-capacity buffers sized from the intrinsics) and
// never throws; the constructor validates and throws std::invalid_argument naming the field.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <vector>

#include "camera/pinhole.hpp"

namespace hfv::vision {

/// Landmark classes, by colour. kEndEffector: the instrument's plate; the others: skin quartets by spot state.
enum class LandmarkClass : std::uint8_t { kNone = 0, kEndEffector = 1, kIdle = 2, kTarget = 3, kDone = 4 };
constexpr int kNumClasses = 4;  // kEndEffector .. kDone
const char* LandmarkClassName(LandmarkClass c);
inline bool IsSkinClass(LandmarkClass c) { return c == LandmarkClass::kIdle || c == LandmarkClass::kTarget ||
                                                  c == LandmarkClass::kDone; }

struct Rgb {
  int r = 0, g = 0, b = 0;  // 0..255
};

/// How a pixel's coverage weight is computed (see the colour rule above).
enum class WeightRule {
  kResponse,  ///< clamp((f - t0) / (t1 - t0), 0, 1): robust to noise; a steep function of the coverage, so the
              ///< rim is nearly binary and the centroid carries a pixelisation error of ~0.05-0.1 px
  kMixture,   ///< the least-squares mixture coverage: linear in the coverage (~0.03 px without noise) but, as
              ///< implemented, not robust to noise and shaded shaft pixels (experimental, not the default)
};

struct BlobParams {
  WeightRule weight_rule = WeightRule::kResponse;
  /// Colours of kEndEffector, kIdle, kTarget, kDone (index = class - 1), from the config's landmarks.colours.
  std::array<Rgb, kNumClasses> colours{Rgb{30, 80, 255}, Rgb{255, 210, 0}, Rgb{255, 0, 0}, Rgb{0, 200, 0}};
  /// Colours every class must reject (f <= 0 at full shade) and may be mixed with on a blob's rim: skin,
  /// instrument, background (at most 4).
  std::vector<Rgb> distractors{Rgb{205, 150, 135}, Rgb{150, 150, 155}, Rgb{25, 20, 20}};
  double min_shade = 0.4;      ///< darkest shade of a lit landmark (the sim's ambient term), (0, 1]
  double opponent_gain = 2.0;  ///< largest k of the class response, >= 1 (see skin_level)
  /// Per skin class (idle, target, done; the end-effector class keeps opponent_gain), k is lowered (not below 1) until the skin's response (distractors[0], full shade) is no more
  /// negative than -skin_level M min_shade, the response of the landmark's own darkest rim. The rim's weight
  /// band then sits at a similar coverage for every colour: with k = 2 the green spots' skin response was -260
  /// (yellow, red: about -90), so their rim weight only rose over coverage 0.82-0.94, a nearly binary and
  /// biased mask (s_d of a green quartet erred by 0.9 px, of a yellow one 0.3 px). 0: k = opponent_gain.
  double skin_level = 1.0;
  double low_level = 0.1;      ///< t0 / M: weight 0 below, in (0, high_level * min_shade)
  double high_level = 0.75;    ///< t1 / (min_shade M): weight 1 above, in (0, 1]
  double dead_zone = 0.08;     ///< coverage weights are shrunk towards 0 by this (see the colour rule)
  double rival_margin = 150.0;  ///< squared residual [grey^2] by which a rival mixture must fit better (~24 sigma^2)
  int subsample = 4;           ///< screen grid step [px], 1..4 (the smallest blob must cover a few samples)
  int min_core_samples = 1;    ///< screen samples a component needs
  double blur_sigma_px = 0.7;  ///< the image's blur (widens the window and the rim)
  double min_area_px2 = 10.0;  ///< plausible blob areas (sum of weights)
  double max_area_px2 = 3000.0;
  double max_asymmetry = 10.0;  ///< normalised third-moment norm above which a blob is not a whole ellipse (off by
                                ///< default: too noise-sensitive to tell a small cut, see max_shape_error_px)
  double max_shape_error_px = 0.28;  ///< Blob::shape_error_px above which a blob is cut, not a whole sphere
  int max_blobs = 64;
};

/// Throws std::invalid_argument naming the field, its value and what was expected (also when a class colour does
/// not reject a distractor or another class).
void ValidateBlobParams(const BlobParams& p);

/// The opponent gain k of class index `cls` (0..3): see BlobParams::skin_level.
double ClassOpponentGain(const BlobParams& p, int cls);

struct Blob {
  LandmarkClass cls = LandmarkClass::kNone;
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();  ///< weighted centroid, absolute px
  double area_px2 = 0.0;                                ///< sum of weights
  Eigen::Matrix2d cov_px2 = Eigen::Matrix2d::Zero();    ///< weighted second central moments
  double asymmetry = 0.0;  ///< |third central moments| / (area sigma^3): 0 for a centrally symmetric blob
  double anisotropy = 0.0;  ///< (l1 - l2) / (l1 + l2) of the second moments whitened by a whole sphere's shape
  double shape_error_px = 0.0;  ///< anisotropy * radius / 2: the centroid shift a chord cut would cause [px]
  bool touches_border = false;  ///< weight on the image border
  bool overflows = false;       ///< weight on the window's edge (merged or larger than its core)
  bool complete = false;        ///< a whole sphere image: usable as a feature
  cv::Rect window;              ///< full-resolution window the moments came from
};

struct DetectStats {
  int components = 0;  ///< screen components
  int blobs = 0;       ///< blobs returned (complete or not)
  int rejected = 0;    ///< blobs with complete = false
  int overflow = 0;    ///< components dropped because max_blobs was reached
  bool bad_image = false;  ///< not height x width CV_8UC3
};

class BlobDetector {
 public:
  /// Validates (ValidateBlobParams, camera::ValidateIntrinsics) and allocates every buffer.
  BlobDetector(const BlobParams& params, const camera::Intrinsics& intrinsics);

  /// Detects the blobs of every class in `rgb` into *blobs (cleared first; capacity reserved at construction).
  /// Real-time safe.
  DetectStats Detect(const cv::Mat& rgb, std::vector<Blob>* blobs);

  /// Class response f and weight w of one pixel for class `cls` (tests, tools).
  double Response(LandmarkClass cls, int r, int g, int b) const;
  double Weight(LandmarkClass cls, int r, int g, int b) const;  ///< coverage weight (see the colour rule)

  const BlobParams& params() const { return params_; }

 private:
  struct Mixture {  // least squares of p = x C + y D: (x, y) = G^-1 (C.p, D.p), G the Gram matrix of C, D
    float d[3];
    float g00, g01, g11;
  };
  struct Rival {  // another class's colour c mixed with a distractor
    float c[3];
    Mixture mix;
  };
  struct ClassModel {
    float c[3];       // colour
    float inv_hi[3];  // 1 / C_ch for high channels, 0 otherwise
    float hi_pad[3];  // 0 for high channels, large otherwise (so they never win the min)
    float lo[3];      // 1 for low channels, 0 otherwise
    float lo_pad[3];  // 0 for low channels, -large otherwise
    float m;          // max channel
    float k;          // opponent gain (ClassOpponentGain)
    float t0, t1, inv_span;
    std::array<Mixture, 4 + kNumClasses - 1> mix;
    int num_mix;
    std::array<Rival, 4 * (kNumClasses - 1)> rivals;
    int num_rivals;
  };
  float ResponseF(const ClassModel& cm, float r, float g, float b) const;
  float CoverageWeight(int cls, float r, float g, float b) const;
  void MeasureBlob(const cv::Mat& rgb, int cls, const cv::Rect& core, Blob* out) const;

  BlobParams params_;
  camera::Intrinsics intrinsics_;
  std::array<ClassModel, kNumClasses> classes_{};
  int grid_w_ = 0, grid_h_ = 0;
  int margin_px_ = 0;
  std::vector<std::uint8_t> labels_;  // grid: class (1..4) or 0; 0x80 marks visited
  std::vector<int> stack_;
  // One grid row of the screen (Detect step 1): channels, best response so far, label (class + 1, or 0).
  std::vector<float> screen_r_, screen_g_, screen_b_, screen_best_, screen_label_;
};

}  // namespace hfv::vision
