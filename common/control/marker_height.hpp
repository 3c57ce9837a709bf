// The plate's height above the tip, learned while the tool moves (hfv-controller, before each contact).
//
// The camera measures the plate's sphere centres in C (hfv/features: image points and their PnP depths); the
// joints give the tool pose X_RT exactly. With the plate's corners c_j known and its height h above the tip
// told (and possibly wrong), each centre is
//   q_j = R_CR (X_RT (c_j - h e_z)) + t_CR,
// where X_CR, the camera pose seen from R, is known only as told (hand-eye error). MarkerHeightEstimator fits
// h together with a small rotation and translation correction of X_CR to the stored samples (Gauss-Newton,
// Gaussian priors around the told values). h separates from t_CR only where the tool's axis turns: a pure
// translation of the tool moves every centre alike whatever h. The estimate says how well it is determined
// (sigma_m, and the spread of the axis over the samples); the caller uses it only when both say so.
//
// Rows are weighted across and along each centre's line of sight (the image fixes the direction far better
// than the PnP depth), and consecutive frames' errors are correlated, so the information is counted as if from
// at most MarkerHeightParams::independent_samples samples.
//
// Real-time safety: Add() and Solve() allocate nothing and never throw (fixed sample ring); the constructor
// validates and may throw std::invalid_argument.
#pragma once

#include <array>
#include <cstddef>

#include "frames/frames.hpp"

namespace hfv::control {

struct MarkerHeightParams {
  double told_height_m = 0.006;            ///< prior mean of h (landmarks.told_marker_height_m) [m]
  double prior_height_sigma_m = 0.002;     ///< prior standard deviation of h [m]
  double prior_rotation_sigma_rad = 0.05;  ///< prior of the camera pose's rotation error, each axis [rad]
  double prior_translation_sigma_m = 0.01; ///< prior of its translation error, each axis [m]
  double across_sigma_m = 2e-5;            ///< a centre's error across its line of sight [m]
  double along_sigma_m = 3e-4;             ///< and along it (the PnP depth) [m]
  double independent_samples = 30.0;       ///< information counted as from at most this many samples
  int iterations = 3;                      ///< Gauss-Newton iterations per Solve()
};

struct MarkerHeightEstimate {
  double height_m = 0.0;          ///< h
  double sigma_m = 0.0;           ///< posterior standard deviation of h [m]
  double axis_spread_rad = 0.0;   ///< RMS angle of the tool axis to its mean over the samples
  frames::Vec3 rotation_C = frames::Vec3::Zero();     ///< X_CR's rotation correction (applied in C) [rad]
  frames::Vec3 translation_C = frames::Vec3::Zero();  ///< and its translation correction [m]
  double rms_across_m = 0.0;      ///< RMS residual across the lines of sight at the solution [m]
  size_t samples = 0;
};

class MarkerHeightEstimator {
 public:
  static constexpr size_t kCapacity = 256;  ///< samples kept (the oldest are replaced)

  /// X_CR_told: the camera pose seen from R as told (X_RC_told^-1); corners_P: the plate's corners (z = 0).
  MarkerHeightEstimator(const MarkerHeightParams& params, const frames::Pose& X_CR_told,
                        const std::array<frames::Vec3, 4>& corners_P);

  /// One sample: the tool pose from the joints and the four measured sphere centres in C, in the corners'
  /// order. Non-finite input is ignored (false).
  bool Add(const frames::Pose& X_RT, const std::array<frames::Vec3, 4>& centres_C);
  /// The same from a camera that has moved (an endoscope on its arm): X_CC0 is the told reference camera C0 (the
  /// one X_CR_told and the fitted correction belong to) in this sample's camera C, from the arm's encoders. The
  /// residual and its line-of-sight weights are taken in C.
  bool Add(const frames::Pose& X_RT, const std::array<frames::Vec3, 4>& centres_C, const frames::Pose& X_CC0);
  /// Fits the stored samples; false (and `out` untouched) without samples or when the normal equations fail.
  bool Solve(MarkerHeightEstimate* out) const;
  void Clear() { count_ = next_ = 0; }
  size_t size() const { return count_; }
  const MarkerHeightParams& params() const { return p_; }

 private:
  struct Sample {
    frames::Pose X_RT;
    std::array<frames::Vec3, 4> centres_C;
    bool moved = false;                          // the camera is not C0: X_CC0 applies
    frames::Pose X_CC0 = frames::Pose::Identity();
  };
  MarkerHeightParams p_;
  frames::Pose X_CR_told_;
  std::array<frames::Vec3, 4> corners_P_;
  std::array<Sample, kCapacity> samples_;
  size_t count_ = 0, next_ = 0;
};

}  // namespace hfv::control
