// Landmark blob detection in the endoscope image: colour segmentation against the configured landmark colours,
// connected components on a subsampled screen, sub-pixel centroids from coverage-weighted moments at full
// resolution, and a shape check that rejects blobs that are not a whole sphere image (cut by an occluder or the
// image border, or merged with a neighbour). Why the rules are what they are: docs/METHOD.md §Features, "Blobs".
//
// Image: CV_8UC3 in R, G, B channel order (what hfv-sim renders and sends on ECM/image_raw). Pixels are absolute
// (the top-left pixel's centre is (0, 0)), as in camera/pinhole.hpp.
//
// Colour rule, for a class colour C with M = max(C), "high" channels C_ch >= M / 2, the others "low":
//   shade  s = min over high channels of p_ch / C_ch
//   f(p)   = M s - k max over low channels (p_ch - s C_ch)      (k: ClassOpponentGain)
//   weight w = clamp((f - t0) / (t1 - t0), 0, 1), t0 = low_level M, t1 = high_level min_shade M   (kResponse)
// f is checked at construction to be <= 0 for the distractors and the other classes. kMixture: see WeightRule.
//
// Pipeline per frame: (1) screen every `subsample`-th pixel of every `subsample`-th row (argmax f above t1 plus
// the screen margin); (2) 8-connected components of one class on the screen; (3) per component, weights and
// moments up to order 3 in a full-resolution window (its box plus a margin for blur and the rim). A blob is
// incomplete (Blob::complete = false) when its weight reaches the image border or the window's edge, when its
// shape error exceeds max_shape_error_px, or when its area is implausible.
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
  kResponse,  ///< clamp((f - t0) / (t1 - t0), 0, 1) (default): robust to noise, but a steep function of the
              ///< coverage, so the rim is nearly binary and the centroid carries a pixelisation error
  /// Experimental, not robust to noise or shaded shaft pixels: a pixel near a blob is fitted, by least squares, as
  /// p = x C + y D for each partner D (a distractor, or another class's colour) and the best fit kept;
  /// w = clamp(x / min_shade, 0, 1), shrunk by dead_zone and rescaled; w = 0 where another class's response is
  /// above its t0 or where a rival mixture fits better by rival_margin. Linear in the coverage on the rim.
  kMixture,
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
  /// Per skin class (idle, target, done; the end-effector class keeps opponent_gain), k is lowered (not below 1)
  /// until the skin's response (distractors[0], full shade) is no more negative than -skin_level M min_shade,
  /// the response of the landmark's own darkest rim, so that every colour's rim weight band sits at a similar
  /// coverage (docs/METHOD.md §Features, "Blobs"). 0: k = opponent_gain.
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
                            ///< at that centroid (stretched radially by 1 / cos(theta))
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
