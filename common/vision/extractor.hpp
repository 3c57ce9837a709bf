// hfv-camera's feature extraction, without DDS: from one RGB frame (and, for the truth depth or the oracle, the
// same tick's ground truth) to the end-effector features s, their depths and validity, and the target spot's
// desired features s_d with their latch state (docs/ARCHITECTURE.md, "The camera").
//
// Frames and units: camera C (OpenCV optical), metres. Features are centred pixels (relative to the principal
// point), point i being landmark corner i of the config (landmarks.corners), as in idl/hfv.idl.
//
// End effector: valid only with exactly four complete blobs of the end-effector colour (vision/blobs.hpp), a
// confident assignment and a PnP residual of at most quartet.max_residual_px (vision/quartet.hpp), or when
// tracked through one lost sphere (ExtractorParams::track_max_frames). A partial or ambiguous set is published
// with valid = false, never as valid.
//
// Skin quartet: the extractor is told no spot pose, no normal and no surface. The spot being servoed to is the
// one the supervisor coloured as the target, so its quartet is the four complete blobs of the target colour (at
// most one such quartet is drawn). They are put in corner order by a single-frame fit (FitQuartet, no prior),
// their centres averaged over frames (sd_average_frames, sd_reset_px), and the pose fitted to the mean centres
// by IPPE (the planar ambiguity resolved by skin_quartet's rule, vision/quartet.hpp). It is published as the
// one entry kTargetQuartet (SpotResult); the controller pairs it with its directive's spot by time.
//
// Oracle (the report's procedure: parity and tests): s and depths are the ground truth's (ellipse centres and
// landmark centres of the same tick), from_oracle = true, and every s_d comes from the true spot frames
// (oracle_X_CS; the plate at the told height) instead of the image. Only the oracle is given spot frames.
//
// Real-time: Process() does not throw; it allocates only inside OpenCV's solvePnP (small matrices). Not
// thread-safe.
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <vector>

#include "camera/pinhole.hpp"
#include "frames/frames.hpp"
#include "vision/blobs.hpp"
#include "vision/quartet.hpp"

namespace hfv::vision {

/// Depth per point. When the chosen depth is not available (no truth of that tick, no target yet) the PnP depth is
/// used, and FeatureResult::depth_mode says so.
enum class DepthMode {
  kPnp,      ///< the z of each landmark at the IPPE pose of the plate (default)
  kTruth,    ///< the z of the ground truth's landmark centres of the same tick
  kDesired   ///< the depths Z* of the target spot's s_d
};
const char* DepthModeName(DepthMode m);

struct ExtractorParams {
  camera::Intrinsics intrinsics;
  BlobParams blobs;
  QuartetParams quartet;
  /// The target skin quartet's fit: looser than the rigid plate's, since on a curved skin the four sphere centres
  /// are not coplanar and the planar fit leaves a larger residual.
  QuartetParams skin_quartet{2.5, 2.5, 3.0, 3, 0.6};
  std::array<Eigen::Vector2d, 4> corners_m{};  ///< landmark corners (x, y) in P and in each S_i [m]
  double sphere_radius_m = 0.0008;
  double told_marker_height_m = 0.006;   ///< plate height above the tip used for s_d [m]
  double skin_landmark_height_m = 0.0008;  ///< skin sphere centres above the skin surface (resting spheres) [m]
  std::vector<frames::Pose> oracle_X_CS;  ///< oracle only: the true spot frames in C (z into the skin); at most 8
  DepthMode depth = DepthMode::kPnp;
  bool oracle = false;
  /// The target quartet's sphere centres: a running mean of at most this many frames, then an exponential mean
  /// with that horizon [frames]; 1: single frame.
  int sd_average_frames = 30;
  double sd_reset_px = 2.0;    ///< a frame this far [px] from the mean at any point restarts it (SpotResult::restarts)
  /// Tracking through one lost sphere: with exactly three complete end-effector blobs (at most one rejected) and
  /// valid features at most 3 ticks back, the three are matched one to one to that pose's sphere images (each
  /// within track_gate_px, the next nearest sphere at least twice as far), the pose is continued from the previous
  /// one with them (TrackQuartet), and the fourth feature is that pose's image of the lost sphere; a rejected blob
  /// of the lost sphere, if any, must lie within track_gate_px of its fitted image. Valid only if the pose moved at
  /// most track_max_step_m / track_max_step_rad since the previous frame, for at most track_max_frames frames in a
  /// row (0: off); then points_found = 3, tracked = true and the quality is halved.
  int track_max_frames = 150;
  double track_gate_px = 6.0;        ///< a blob's distance from the previous pose's sphere image [px]
  double track_max_step_m = 0.002;   ///< plate translation between two frames [m]
  double track_max_step_rad = 0.05;  ///< plate rotation between two frames [rad]
  /// Pull of the previous frame's pose on a three-blob fit: 1 px per this much motion (three points leave one
  /// direction of the plate's pose nearly free).
  double track_prior_scale_m = 0.001;
  double track_prior_scale_rad = 0.02;
};

/// Throws std::invalid_argument naming the field (also via ValidateBlobParams / ValidateQuartetParams).
void ValidateExtractorParams(const ExtractorParams& p);

/// Ground truth of one tick (idl GroundTruth), for the truth depth and the oracle.
struct TruthInput {
  std::array<frames::Vec3, 4> ee_C_m{};                   ///< landmark centres in C [m]
  std::array<Eigen::Vector2d, 4> ee_image_centred_px{};  ///< their analytic ellipse centres, centred px
};

struct FeatureResult {
  camera::Features s_px = camera::Features::Zero();  ///< centred px, corner order
  camera::Depths depth_m = camera::Depths::Zero();
  DepthMode depth_mode = DepthMode::kPnp;  ///< the depth actually used
  bool valid = false;
  bool ordering_confident = false;
  int points_found = 0;   ///< complete end-effector blobs
  int points_rejected = 0;  ///< end-effector blobs rejected as incomplete
  double residual_px = 0.0;
  double quality = 0.0;  ///< 0..1: 1 - residual / max_residual when valid, else 0
  bool from_oracle = false;
  bool tracked = false;    ///< valid from three blobs and the previous pose (ExtractorParams::track_max_frames)
  int tracked_frames = 0;  ///< frames in a row tracked, this one included
  bool pose_ok = false;
  frames::Pose X_CP = frames::Pose::Identity();  ///< plate pose from PnP (pose_ok)
};

/// One spot's estimate from its quartet's mean pose. While the quartet is seen and fits, it is recomputed each frame
/// (visible, latched = false, latched_tick = this tick); when it is covered or fails, the last good value is kept
/// (visible = false, latched = true, latched_tick = the frame it came from); before any was seen, valid = false.
struct SpotResult {
  int spot_id = 0;
  /// The plate with the tip on the spot: the quartet lifted along its normal by told_marker_height_m, projected as
  /// analytic ellipse centres.
  camera::Features s_d_px = camera::Features::Zero();
  camera::Depths depth_m = camera::Depths::Zero();
  frames::Vec3 normal_C = frames::Vec3::Zero();      ///< skin normal, out of the skin (towards the camera side)
  frames::Vec3 position_C_m = frames::Vec3::Zero();  ///< spot centre on the skin surface
  /// The spot frame estimate: origin on the skin under the quartet's origin (the spheres rest
  /// skin_landmark_height_m above the skin), z = -normal_C.
  frames::Pose X_CS = frames::Pose::Identity();
  /// Standard deviations of the normal's direction (worst direction) [rad] and of the position [m]:
  /// QuartetUncertainty with the single-frame residual over the square root of the frames averaged, plus a 0.1 px
  /// centroid bias that averaging does not remove.
  double normal_sigma_rad = 0.0;
  double position_sigma_m = 0.0;
  bool valid = false;
  bool visible = false;
  bool latched = false;
  std::uint64_t latched_tick = 0;
  LandmarkClass colour = LandmarkClass::kNone;  ///< colour the quartet was last seen in
  double residual_px = 0.0;                     ///< of the latest fit the value comes from
  frames::Vec3 other_normal_C = frames::Vec3::Zero();  ///< the planar ambiguity's other pose: its normal (out)
  double other_residual_px = 1e9;                      ///< and its residual (1e9: none)
  std::array<Eigen::Vector2d, 4> centres_px{};          ///< the mean sphere image centres (absolute px, corner order)
  int frames_averaged = 0;                      ///< frames in the mean, <= sd_average_frames (0: none)
  int restarts = 0;                             ///< times the mean was restarted by a disagreeing frame
};

/// spot_id of the entry that holds the target-coloured quartet (idl TARGET_QUARTET).
constexpr int kTargetQuartet = 255;

struct FrameResult {
  FeatureResult features;
  std::vector<SpotResult> spots;  ///< the target quartet (one entry, kTargetQuartet); oracle: one per spot
  int target_spot = -1;           ///< index into spots of the target quartet when its s_d is valid; -1 otherwise
  DetectStats detect;
};

class FeatureExtractor {
 public:
  /// Validates `params` and allocates every buffer.
  explicit FeatureExtractor(const ExtractorParams& params);

  /// Processes the frame of `tick`. `truth` may be nullptr (then kTruth falls back to PnP and the oracle yields
  /// invalid features). The image is not read in oracle mode.
  const FrameResult& Process(const cv::Mat& rgb, std::uint64_t tick, const TruthInput* truth);

  /// Forgets every latched s_d.
  void Reset();

  /// The told camera pose in R of the frames from now on, for an endoscope that moves (its arm's encoders composed
  /// with the told calibration); without a call, the pose the params were made with. When it differs from the
  /// previous one: the target quartet's estimate (the latched value while the tool covers it) and the end-effector
  /// tracking prior are carried into the new camera frame by the relative motion, the running mean of the quartet's
  /// centres restarts (pixels of two views do not average), and the side rule's point (the RCM, in C) follows.
  /// Not for the oracle (its spot frames are fixed in C). Real-time safe.
  void SetCameraPose(const frames::Pose& X_RC);

  const FrameResult& last() const { return result_; }
  const ExtractorParams& params() const { return params_; }
  const camera::PinholeCamera& camera() const { return camera_; }
  /// s_d of spot i from the oracle's spot frames (what the oracle publishes). Precondition: i < oracle_X_CS.size().
  const SpotResult& geometric_spot(size_t i) const { return geometric_[i]; }

 private:
  void ProcessEndEffector(std::uint64_t tick, const TruthInput* truth);
  void ProcessSpots(std::uint64_t tick);
  bool SpotFromPose(const frames::Pose& X_CQ, SpotResult* out) const;
  void ApplyDepth(const TruthInput* truth);

  ExtractorParams params_;
  camera::PinholeCamera camera_;
  BlobDetector detector_;
  std::vector<Blob> blobs_;
  std::vector<SpotResult> geometric_;  // oracle: s_d from oracle_X_CS
  struct SpotMean {  // running mean of a spot's ordered sphere centres [px, absolute]
    SpotMean() {
      for (Eigen::Vector2d& c : centres_px) c.setZero();
    }
    std::array<Eigen::Vector2d, 4> centres_px;
    double residual_px = 0.0;  // running mean of the single-frame fits' residuals
    int n = 0;
  };
  SpotMean mean_;
  bool TrackEndEffector(const std::array<Eigen::Vector2d, 4>& pts, const Blob* rejected, std::uint64_t tick);
  // The previous frame's plate pose, when its features were valid (the prior of TrackEndEffector).
  bool have_prior_ = false;
  std::uint64_t prior_tick_ = 0;
  frames::Pose X_CP_prior_ = frames::Pose::Identity();
  int tracked_frames_ = 0;
  bool have_camera_pose_ = false;
  frames::Pose X_RC_ = frames::Pose::Identity();  // the camera pose of the last SetCameraPose
  FrameResult result_;
};

}  // namespace hfv::vision
