// hfv-camera's feature extraction, without DDS: from one RGB frame (and, for the truth depth or the oracle, the
// same tick's ground truth) to the end-effector features s, their depths and validity, and every spot's desired
// features s_d with their latch state.
//
// Frames and units: camera C (OpenCV optical), metres. Features are centred pixels (relative to the principal
// point), point i being landmark corner i of the config (landmarks.corners), as in idl/hfv.idl.
//
// End effector: the blobs of the end-effector colour. Valid only when exactly four complete blobs are found (a
// partly hidden or cut one is rejected by the blob detector, see vision/blobs.hpp), the quartet's assignment is
// confident and its PnP residual is at most quartet.max_residual_px (vision/quartet.hpp). A partial or ambiguous
// set is published with valid = false, never as valid.
// Tracking through one lost sphere: when exactly three complete end-effector blobs are found (and at most one
// rejected) and the features of a frame at most 3 ticks back were valid, the three are matched to that pose's
// sphere images (each within track_gate_px, the next nearest sphere at least twice as far, one to one), the pose
// is continued from the previous one with those three (TrackQuartet), and the fourth feature is that pose's image
// of the lost sphere. Three points leave no spare equation, so the fit's residual cannot expose a wrong match; a
// rejected blob of the lost sphere, if there is one, must lie within track_gate_px of its fitted image. Valid only
// if the pose moved at most track_max_step_m / track_max_step_rad since the previous frame, for at most
// track_max_frames frames in a row (0: no tracking); then points_found = 3, tracked = true and the quality is
// halved. A sphere cut by the shaft's silhouette, or one the blob detector rejects as cut though
// it is whole (it lies over the shaft's rim), then no longer stops the approach.
// Depth per point (DepthMode): kPnp, the z of each landmark at the IPPE pose of the plate (default); kTruth, the
// z of the ground truth's landmark centres of the same tick; kDesired, the depths Z* of the target spot's s_d
// (the spot whose quartet was last seen in the target colour). When the chosen depth is not available (no truth
// of that tick, no target yet) the PnP depth is used and Features::depth_mode says so.
//
// Skin quartets: the extractor is told no spot pose, no normal and no surface. The spot being servoed to is the
// one the supervisor has coloured as the target, so its quartet is the four complete blobs of the target colour
// (at most one such quartet is ever drawn); it is published as the one entry kTargetQuartet, and the controller
// pairs it with its directive's spot by time (docs/ARCHITECTURE.md). Its centres are put in corner order by a
// single-frame fit (FitQuartet, no prior), averaged over the frames they are seen in (a running mean of at most
// sd_average_frames frames, then an exponential mean with that horizon: the skin does not move), and the
// quartet's pose is fitted to the mean centres by IPPE with the lower-residual pose of the planar two-pose
// ambiguity (on a curved skin the four sphere centres are not coplanar: the planar fit's residual says how
// far). A frame whose centres differ from the mean by more than sd_reset_px at any point (the skin or the
// quartet was bumped, or the target moved to another spot) restarts the mean (SpotResult::restarts counts it).
// From the pose: the spot frame estimate (origin on the skin under the quartet's origin, z into the skin; the
// spheres rest skin_landmark_height_m above the skin), its uncertainty (QuartetUncertainty with the
// single-frame residual over the square root of the frames averaged, plus a 0.1 px centroid bias that averaging
// does not remove) and s_d (the plate with the tip on the spot: the quartet lifted along its normal by
// told_marker_height_m, projected as analytic ellipse centres). While the target quartet is seen and fits, the
// value is recomputed each frame (visible, latched = false, latched_tick = this tick); when it is covered or
// fails, the last good value is kept (visible = false, latched = true, latched_tick = the frame it came from);
// before any target quartet was seen the entry is valid = false. SpotResult::frames_averaged says how many
// frames the mean holds.
// Oracle (the report's procedure, parity and tests): s and depths are the ground truth's (ellipse centres and
// landmark centres of the same tick), from_oracle = true, and every s_d is computed from the true spot frames
// (oracle_X_CS: the tip on the spot, the plate at the told height) instead of the image. Only the oracle is
// given spot frames.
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

enum class DepthMode { kPnp, kTruth, kDesired };
const char* DepthModeName(DepthMode m);

struct ExtractorParams {
  camera::Intrinsics intrinsics;
  BlobParams blobs;
  QuartetParams quartet;
  /// The target skin quartet's fit: on a curved skin its four sphere centres are not coplanar (a cylinder of
  /// 60 mm radius lifts the corners of a 12 mm quartet ~0.3 mm off its plane), so the planar fit leaves a larger
  /// residual than the rigid plate's; the corner order stays unambiguous (every other assignment of the
  /// asymmetric quadrilateral is millimetres off).
  QuartetParams skin_quartet{2.5, 2.5, 3.0, 3, 0.6};
  std::array<Eigen::Vector2d, 4> corners_m{};  ///< landmark corners (x, y) in P and in each S_i [m]
  double sphere_radius_m = 0.0008;
  double told_marker_height_m = 0.006;   ///< plate height above the tip used for s_d [m]
  double skin_landmark_height_m = 0.0008;  ///< skin sphere centres above the skin surface (resting spheres) [m]
  std::vector<frames::Pose> oracle_X_CS;  ///< oracle only: the true spot frames in C (z into the skin); at most 8
  DepthMode depth = DepthMode::kPnp;
  bool oracle = false;
  int sd_average_frames = 30;  ///< horizon of the running mean of each spot's s_d [frames], 1: single frame
  double sd_reset_px = 2.0;    ///< a fit this far [px] from the mean (any point) restarts it
  int track_max_frames = 150;        ///< frames in a row tracked with one end-effector sphere lost (0: off)
  double track_gate_px = 6.0;        ///< a blob's distance from the previous pose's sphere image [px]
  double track_max_step_m = 0.002;   ///< plate translation between two frames [m]
  double track_max_step_rad = 0.05;  ///< plate rotation between two frames [rad]
  /// Pull of the previous frame's pose on a three-blob fit: 1 px per this much motion (three points leave one
  /// direction of the plate's pose nearly free; a weak pull lets noise walk along it frame by frame).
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
  bool tracked = false;    ///< valid from three blobs and the previous pose (see the header)
  int tracked_frames = 0;  ///< frames in a row tracked, this one included
  bool pose_ok = false;
  frames::Pose X_CP = frames::Pose::Identity();  ///< plate pose from PnP (pose_ok)
};

struct SpotResult {
  int spot_id = 0;
  camera::Features s_d_px = camera::Features::Zero();
  camera::Depths depth_m = camera::Depths::Zero();
  frames::Vec3 normal_C = frames::Vec3::Zero();      ///< skin normal, out of the skin (towards the camera side)
  frames::Vec3 position_C_m = frames::Vec3::Zero();  ///< spot centre on the skin surface
  frames::Pose X_CS = frames::Pose::Identity();      ///< the spot frame estimate (z = -normal_C, origin = position)
  double normal_sigma_rad = 0.0;   ///< standard deviation of the normal's direction (worst direction) [rad]
  double position_sigma_m = 0.0;   ///< standard deviation of the position [m]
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
  FrameResult result_;
};

}  // namespace hfv::vision
