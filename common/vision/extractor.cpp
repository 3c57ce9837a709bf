#include "vision/extractor.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::vision {

namespace {

[[noreturn]] void Reject(const std::string& field, double value, const std::string& expected) {
  std::ostringstream s;
  s << "extractor params: " << field << " = " << value << ", expected " << expected;
  throw std::invalid_argument(s.str());
}

constexpr size_t kMaxSpots = 16;  // idl kMaxSpots

}  // namespace

const char* DepthModeName(DepthMode m) {
  switch (m) {
    case DepthMode::kPnp: return "pnp";
    case DepthMode::kTruth: return "truth";
    case DepthMode::kDesired: return "desired";
  }
  return "?";
}

void ValidateExtractorParams(const ExtractorParams& p) {
  camera::ValidateIntrinsics(p.intrinsics);
  ValidateBlobParams(p.blobs);
  ValidateQuartetParams(p.quartet);
  ValidateQuartetParams(p.skin_quartet);
  if (!(p.track_prior_scale_m > 0.0) || !(p.track_prior_scale_rad > 0.0)) {
    Reject("track_prior_scale_m / _rad", p.track_prior_scale_m, "> 0");
  }
  if (!(p.sphere_radius_m > 0.0 && p.sphere_radius_m <= 0.002)) {
    Reject("sphere_radius_m", p.sphere_radius_m, "in (0, 0.002] m");
  }
  if (!(p.told_marker_height_m > 0.0 && p.told_marker_height_m < 0.1)) {
    Reject("told_marker_height_m", p.told_marker_height_m, "in (0, 0.1) m");
  }
  if (!(p.skin_landmark_height_m >= 0.0 && p.skin_landmark_height_m < 0.01)) {
    Reject("skin_landmark_height_m", p.skin_landmark_height_m, "in [0, 0.01) m");
  }
  if (p.oracle_X_CS.size() > kMaxSpots) Reject("oracle_X_CS.size()", double(p.oracle_X_CS.size()), "<= 16 spots");
  if (!p.oracle && !p.oracle_X_CS.empty()) Reject("oracle_X_CS.size()", double(p.oracle_X_CS.size()), "0 without the oracle");
  for (size_t i = 0; i < p.oracle_X_CS.size(); ++i) {
    if (!frames::IsValidPose(p.oracle_X_CS[i])) Reject("oracle_X_CS[" + std::to_string(i) + "]", 0, "a valid pose");
  }
  for (const auto& c : p.corners_m) {
    if (!c.allFinite()) Reject("corners_m", 0, "finite corners");
  }
  if (p.sd_average_frames < 1 || p.sd_average_frames > 100000) {
    Reject("sd_average_frames", p.sd_average_frames, "1..100000 frames");
  }
  if (!(p.sd_reset_px > 0.0)) Reject("sd_reset_px", p.sd_reset_px, "> 0 px");
  if (p.track_max_frames < 0 || p.track_max_frames > 100000) {
    Reject("track_max_frames", p.track_max_frames, "0..100000 frames");
  }
  if (!(p.track_gate_px > 0.0)) Reject("track_gate_px", p.track_gate_px, "> 0 px");
  if (!(p.track_max_step_m > 0.0)) Reject("track_max_step_m", p.track_max_step_m, "> 0 m");
  if (!(p.track_max_step_rad > 0.0)) Reject("track_max_step_rad", p.track_max_step_rad, "> 0 rad");
}

FeatureExtractor::FeatureExtractor(const ExtractorParams& params)
    : params_(params), camera_(params.intrinsics), detector_(params.blobs, params.intrinsics) {
  ValidateExtractorParams(params_);
  blobs_.reserve(params_.blobs.max_blobs);
  const size_t n = params_.oracle_X_CS.size();
  geometric_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    frames::Pose X_CQ = params_.oracle_X_CS[i];
    X_CQ.translation() -= params_.skin_landmark_height_m * X_CQ.linear().col(2);
    geometric_[i].spot_id = static_cast<int>(i);
    if (!SpotFromPose(X_CQ, &geometric_[i])) {
      Reject("oracle_X_CS[" + std::to_string(i) + "]", 0, "a lifted quartet in front of the camera");
    }
    geometric_[i].valid = true;
  }
  Reset();
}

void FeatureExtractor::Reset() {
  result_.spots.assign(params_.oracle ? geometric_.size() : 1, SpotResult{});
  if (!params_.oracle) result_.spots[0].spot_id = kTargetQuartet;
  mean_ = SpotMean{};
  result_.target_spot = -1;
  have_prior_ = false;
  tracked_frames_ = 0;
}

void FeatureExtractor::SetCameraPose(const frames::Pose& X_RC) {
  if (!have_camera_pose_) {
    have_camera_pose_ = true;
    X_RC_ = X_RC;
    params_.skin_quartet.side_point_C = X_RC.inverse().translation();
    return;
  }
  if (X_RC.matrix() == X_RC_.matrix()) return;
  const frames::Pose X_NO = X_RC.inverse() * X_RC_;  // the previous camera O in the new one N
  X_RC_ = X_RC;
  params_.skin_quartet.side_point_C = X_RC.inverse().translation();
  mean_.n = 0;
  if (have_prior_) X_CP_prior_ = X_NO * X_CP_prior_;
  SpotResult& out = result_.spots[0];
  if (params_.oracle || !out.valid) return;
  // The quartet's pose from the spot frame (the spheres rest skin_landmark_height_m above the skin, along -z).
  frames::Pose X_CQ = out.X_CS;
  X_CQ.translation() -= params_.skin_landmark_height_m * out.X_CS.linear().col(2);
  SpotResult moved = out;
  if (!SpotFromPose(X_NO * X_CQ, &moved)) {
    out.valid = false;
    return;
  }
  moved.other_normal_C = X_NO.linear() * out.other_normal_C;
  out = moved;
}

bool FeatureExtractor::SpotFromPose(const frames::Pose& X_CQ, SpotResult* out) const {
  // The plate with the tip on the spot: sphere centres told_marker_height above the surface, i.e.
  // (told height - skin landmark height) above the skin spheres' plane, along -z_Q.
  const frames::Vec3 z = X_CQ.linear().col(2);
  const double lift = params_.told_marker_height_m - params_.skin_landmark_height_m;
  for (int i = 0; i < 4; ++i) {
    const frames::Vec3 q = X_CQ * frames::Vec3(params_.corners_m[i].x(), params_.corners_m[i].y(), 0.0) - lift * z;
    camera::SphereImage img;
    if (camera::ProjectSphere(camera_, q, params_.sphere_radius_m, &img) != camera::SphereStatus::kOk) return false;
    out->s_d_px.segment<2>(2 * i) = img.centre_centred_px;
    out->depth_m(i) = q.z();
  }
  out->normal_C = -z;
  out->position_C_m = X_CQ.translation() + params_.skin_landmark_height_m * z;
  out->X_CS = X_CQ;
  out->X_CS.translation() = out->position_C_m;
  return true;
}

const FrameResult& FeatureExtractor::Process(const cv::Mat& rgb, std::uint64_t tick, const TruthInput* truth) {
  if (params_.oracle) {
    result_.detect = DetectStats{};
    for (size_t i = 0; i < geometric_.size(); ++i) {
      result_.spots[i] = geometric_[i];
      result_.spots[i].visible = true;
      result_.spots[i].latched_tick = tick;
    }
    FeatureResult& f = result_.features;
    f = FeatureResult{};
    f.from_oracle = true;
    f.depth_mode = DepthMode::kTruth;
    if (truth != nullptr) {
      bool finite = true;
      for (int i = 0; i < 4; ++i) {
        f.s_px.segment<2>(2 * i) = truth->ee_image_centred_px[i];
        f.depth_m(i) = truth->ee_C_m[i].z();
        finite = finite && truth->ee_image_centred_px[i].allFinite() && truth->ee_C_m[i].allFinite() &&
                 truth->ee_C_m[i].z() > camera::kMinDepth_m;
      }
      f.points_found = finite ? 4 : 0;
      f.valid = finite;
      f.ordering_confident = finite;
      f.quality = finite ? 1.0 : 0.0;
    }
    return result_;
  }
  result_.detect = detector_.Detect(rgb, &blobs_);
  ProcessSpots(tick);
  ProcessEndEffector(tick, truth);
  return result_;
}

void FeatureExtractor::ProcessSpots(std::uint64_t tick) {
  SpotResult& out = result_.spots[0];
  out.visible = false;
  if (out.valid) out.latched = true;
  result_.target_spot = -1;
  // The target quartet: exactly four complete blobs of the target colour, and none cut.
  std::array<Eigen::Vector2d, 4> pts;
  int found = 0;
  bool spoiled = false;
  for (const Blob& blob : blobs_) {
    if (blob.cls != LandmarkClass::kTarget) continue;
    if (!blob.complete) {
      spoiled = true;
      continue;
    }
    if (found < 4) pts[static_cast<size_t>(found)] = blob.centre_px;
    ++found;
  }
  if (found == 4 && !spoiled) {
    const QuartetFit single =
        FitQuartet(camera_, pts, params_.corners_m, params_.sphere_radius_m, nullptr, params_.skin_quartet);
    if (single.confident) {
      std::array<Eigen::Vector2d, 4> ordered;
      for (int i = 0; i < 4; ++i) ordered[static_cast<size_t>(i)] = pts[static_cast<size_t>(single.order[i])];
      // Running mean of the ordered centres, restarted by a frame that disagrees (bumped, or another quartet).
      SpotMean& m = mean_;
      double disagreement = 0.0;
      for (size_t c = 0; c < 4; ++c) disagreement = std::max(disagreement, (ordered[c] - m.centres_px[c]).norm());
      int restarts = out.restarts;
      if (m.n > 0 && disagreement > params_.sd_reset_px) {
        m.n = 0;
        ++restarts;
      }
      m.n = std::min(m.n + 1, params_.sd_average_frames);
      const double a = 1.0 / m.n;
      for (size_t c = 0; c < 4; ++c) m.centres_px[c] += a * (ordered[c] - m.centres_px[c]);
      m.residual_px += a * (single.residual_px - m.residual_px);
      const QuartetFit fit =
          FitQuartet(camera_, m.centres_px, params_.corners_m, params_.sphere_radius_m, nullptr, params_.skin_quartet);
      SpotResult candidate = out;
      if (fit.ok && SpotFromPose(fit.X_CQ, &candidate)) {
        // The mean's error per centre: a single frame's residual over the root of the frames averaged, plus a
        // fixed centroid bias that no averaging removes (about 0.1 px: blur and shading shift a small blob's
        // centroid from its ellipse centre, vision_test).
        const double bias_px = 0.1;
        const double sigma_px = std::sqrt(m.residual_px * m.residual_px / static_cast<double>(m.n) + bias_px * bias_px);
        const PoseUncertainty u =
            QuartetUncertainty(camera_, fit.X_CQ, params_.corners_m, params_.sphere_radius_m, sigma_px);
        candidate.normal_sigma_rad = u.ok ? u.normal_sigma_rad : 1.0;
        candidate.position_sigma_m = u.ok ? u.position_sigma_m : 1.0;
        candidate.frames_averaged = m.n;
        candidate.restarts = restarts;
        candidate.valid = true;
        candidate.visible = true;
        candidate.latched = false;
        candidate.latched_tick = tick;
        candidate.colour = LandmarkClass::kTarget;
        candidate.residual_px = fit.residual_px;
        candidate.other_normal_C = -fit.other_pose_normal_C;
        candidate.other_residual_px = fit.other_pose_residual_px;
        for (size_t c = 0; c < 4; ++c) candidate.centres_px[c] = m.centres_px[static_cast<size_t>(fit.order[c])];
        out = candidate;
      }
    }
  }
  if (out.valid) result_.target_spot = 0;
}

void FeatureExtractor::ProcessEndEffector(std::uint64_t tick, const TruthInput* truth) {
  FeatureResult& f = result_.features;
  f = FeatureResult{};
  std::array<Eigen::Vector2d, 4> pts;
  int found = 0, rejected = 0;
  const Blob* rejected_blob = nullptr;
  for (const Blob& b : blobs_) {
    if (b.cls != LandmarkClass::kEndEffector) continue;
    if (!b.complete) {
      ++rejected;
      rejected_blob = &b;
      continue;
    }
    if (found < 4) pts[found] = b.centre_px;
    ++found;
  }
  f.points_found = found;
  f.points_rejected = rejected;
  // The prior only from a recent frame: at most 3 ticks back (a realtime camera may skip a frame or two).
  const bool had_prior = have_prior_ && tick > prior_tick_ && tick - prior_tick_ <= 3;
  have_prior_ = false;
  if (found == 3 && rejected <= 1 && had_prior && TrackEndEffector(pts, rejected_blob, tick)) {
    ApplyDepth(truth);
    return;
  }
  tracked_frames_ = 0;
  if (found != 4) return;
  const QuartetFit fit = FitQuartet(camera_, pts, params_.corners_m, params_.sphere_radius_m, nullptr, params_.quartet);
  if (!fit.ok) return;
  f.ordering_confident = fit.confident;
  f.residual_px = fit.residual_px;
  f.pose_ok = true;
  f.X_CP = fit.X_CQ;
  const camera::Intrinsics& k = params_.intrinsics;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector2d& p = pts[fit.order[i]];
    f.s_px.segment<2>(2 * i) = Eigen::Vector2d(p.x() - k.cx_px, p.y() - k.cy_px);
    f.depth_m(i) = (fit.X_CQ * frames::Vec3(params_.corners_m[i].x(), params_.corners_m[i].y(), 0.0)).z();
  }
  f.depth_mode = DepthMode::kPnp;
  ApplyDepth(truth);
  f.valid = rejected == 0 && fit.confident && fit.residual_px <= params_.quartet.max_residual_px &&
            f.s_px.allFinite() && (f.depth_m.array() > camera::kMinDepth_m).all();
  f.quality = f.valid ? std::clamp(1.0 - fit.residual_px / params_.quartet.max_residual_px, 0.0, 1.0) : 0.0;
  if (f.valid) {
    have_prior_ = true;
    prior_tick_ = tick;
    X_CP_prior_ = fit.X_CQ;
    return;
  }
  // Four blobs that do not fit: one may be a sphere the shaft cuts without the detector seeing the cut (its
  // centroid pulled off). With a recent pose, track from each three and keep the best, the fourth then held to
  // the same gate as a rejected blob of the lost sphere.
  if (!had_prior || rejected != 0) return;
  const FeatureResult four = result_.features;
  const frames::Pose prior = X_CP_prior_;
  const int frames_before = tracked_frames_;
  // Tracks from the three blobs other than `out`, that one held to the gate as a rejected blob would be.
  auto track_without = [&](int out) {
    std::array<Eigen::Vector2d, 4> three;
    for (int i = 0, j = 0; i < 4; ++i) {
      if (i != out) three[static_cast<size_t>(j++)] = pts[static_cast<size_t>(i)];
    }
    Blob left_out;
    left_out.centre_px = pts[static_cast<size_t>(out)];
    result_.features = four;
    X_CP_prior_ = prior;
    tracked_frames_ = frames_before;
    have_prior_ = false;
    return TrackEndEffector(three, &left_out, tick);
  };
  int best = -1;
  double best_residual = 1e300;
  for (int out = 0; out < 4; ++out) {
    if (track_without(out) && result_.features.residual_px < best_residual) {
      best = out;
      best_residual = result_.features.residual_px;
    }
  }
  if (best >= 0 && track_without(best)) {
    ApplyDepth(truth);
    return;
  }
  result_.features = four;
  X_CP_prior_ = prior;
  tracked_frames_ = frames_before;
  have_prior_ = false;
}

bool FeatureExtractor::TrackEndEffector(const std::array<Eigen::Vector2d, 4>& pts, const Blob* rejected,
                                        std::uint64_t tick) {
  if (params_.track_max_frames <= 0 || tracked_frames_ >= params_.track_max_frames) return false;
  std::array<Eigen::Vector2d, 4> predicted;
  if (!QuartetImage(camera_, X_CP_prior_, params_.corners_m, params_.sphere_radius_m, &predicted)) return false;
  // One to one and unambiguous: each blob to its nearest predicted sphere, within the gate, the next nearest at
  // least twice as far, no sphere taken twice.
  std::array<int, 3> corner_of{};
  std::array<bool, 4> taken{};
  for (int k = 0; k < 3; ++k) {
    int best = -1;
    double d_best = 1e300, d_second = 1e300;
    for (int c = 0; c < 4; ++c) {
      const double d = (pts[k] - predicted[c]).norm();
      if (d < d_best) {
        d_second = d_best;
        d_best = d;
        best = c;
      } else if (d < d_second) {
        d_second = d;
      }
    }
    if (best < 0 || d_best > params_.track_gate_px || d_second < 2.0 * d_best || taken[best]) return false;
    taken[best] = true;
    corner_of[k] = best;
  }
  const QuartetTrack track =
      TrackQuartet(camera_, X_CP_prior_, {pts[0], pts[1], pts[2]}, corner_of, params_.corners_m, params_.sphere_radius_m,
                   params_.track_prior_scale_m, params_.track_prior_scale_rad);
  if (!track.ok || !(track.residual_px <= params_.quartet.max_residual_px) || track.step_m > params_.track_max_step_m ||
      track.step_rad > params_.track_max_step_rad) {
    return false;
  }
  std::array<Eigen::Vector2d, 4> image;
  if (!QuartetImage(camera_, track.X_CQ, params_.corners_m, params_.sphere_radius_m, &image)) return false;
  // Three points fix the pose without a spare equation, so the fit's residual cannot reveal a wrong one. What can:
  // a blob of the lost sphere that the detector saw but rejected (cut by the shaft or the border, or over the
  // shaft's rim) must lie near where the fitted pose puts that sphere (a cut moves the centroid by up to about
  // the sphere's image radius, which the gate allows).
  const int lost = static_cast<int>(std::find(taken.begin(), taken.end(), false) - taken.begin());
  if (rejected != nullptr && (rejected->centre_px - image[lost]).norm() > params_.track_gate_px) return false;
  FeatureResult f = result_.features;  // points_found and points_rejected as counted
  const camera::Intrinsics& k = params_.intrinsics;
  std::array<Eigen::Vector2d, 4> by_corner = image;  // the lost sphere: its image at the tracked pose
  for (int j = 0; j < 3; ++j) by_corner[corner_of[j]] = pts[j];
  for (int i = 0; i < 4; ++i) {
    f.s_px.segment<2>(2 * i) = Eigen::Vector2d(by_corner[i].x() - k.cx_px, by_corner[i].y() - k.cy_px);
    f.depth_m(i) = (track.X_CQ * frames::Vec3(params_.corners_m[i].x(), params_.corners_m[i].y(), 0.0)).z();
  }
  f.depth_mode = DepthMode::kPnp;
  f.pose_ok = true;
  f.X_CP = track.X_CQ;
  f.residual_px = track.residual_px;
  f.ordering_confident = true;
  f.valid = f.s_px.allFinite() && (f.depth_m.array() > camera::kMinDepth_m).all();
  if (!f.valid) return false;
  f.tracked = true;
  f.tracked_frames = ++tracked_frames_;
  f.quality = 0.5 * std::clamp(1.0 - track.residual_px / params_.quartet.max_residual_px, 0.0, 1.0);
  result_.features = f;
  have_prior_ = true;
  prior_tick_ = tick;
  X_CP_prior_ = track.X_CQ;
  return true;
}

void FeatureExtractor::ApplyDepth(const TruthInput* truth) {
  FeatureResult& f = result_.features;
  if (params_.depth == DepthMode::kTruth && truth != nullptr) {
    camera::Depths z;
    for (int i = 0; i < 4; ++i) z(i) = truth->ee_C_m[i].z();
    if (z.allFinite()) {
      f.depth_m = z;
      f.depth_mode = DepthMode::kTruth;
    }
  } else if (params_.depth == DepthMode::kDesired && result_.target_spot >= 0) {
    f.depth_m = result_.spots[result_.target_spot].depth_m;
    f.depth_mode = DepthMode::kDesired;
  }
}

}  // namespace hfv::vision
