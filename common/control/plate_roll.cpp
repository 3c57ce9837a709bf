#include "control/plate_roll.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ik/ik.hpp"

namespace hfv::control {
namespace {

using frames::Vec3;
constexpr double kNoGap = -std::numeric_limits<double>::infinity();

struct Disc {  // a sphere's image: centre (absolute px), radius (px), depth of its centre (m)
  camera::Vec2 c;
  double r_px;
  double z_m;
};

bool SphereDisc(const camera::PinholeCamera& camera, const Vec3& p_C, double radius_m, Disc* out) {
  camera::SphereImage img;
  if (camera::ProjectSphere(camera, p_C, radius_m, &img) != camera::SphereStatus::kOk) return false;
  out->c = img.centre_px;
  out->r_px = std::sqrt(img.area_px2 / M_PI);
  out->z_m = p_C.z();
  return true;
}

// The gap between a disc and a capped cylinder a-b of radius r (camera frame) in front of it, in the image:
// the distance from the disc's centre to the cylinder's projected axis minus both image radii. A cylinder
// point behind the sphere's centre does not cover it. +inf when the cylinder is nowhere in front.
double CylinderGapPx(const camera::PinholeCamera& camera, const Disc& d, const Vec3& a, const Vec3& b, double r) {
  constexpr int kSamples = 24;  // along the axis: perspective makes the projected axis's depth non-linear
  const double f = camera.intrinsics().fx_px;
  double gap = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= kSamples; ++i) {
    const Vec3 p = a + (b - a) * (static_cast<double>(i) / kSamples);
    if (!(p.z() > camera::kMinDepth_m) || p.z() >= d.z_m) continue;
    camera::Vec2 uv;
    if (camera.Project(p, &uv) != camera::ProjectStatus::kOk) continue;
    gap = std::min(gap, (uv - d.c).norm() - d.r_px - f * r / p.z());
  }
  return gap;
}

}  // namespace

frames::Pose RollAboutZ(const frames::Pose& X_AS, double roll_rad) {
  frames::Pose out = X_AS;
  out.linear() = X_AS.linear() * Eigen::AngleAxisd(roll_rad, Vec3::UnitZ()).toRotationMatrix();
  return out;
}

frames::Pose LookAsidePose(const camera::PinholeCamera& camera, const frames::Pose& X_RC, const frames::Pose& X_RT,
                           double step_m, bool other_side) {
  const Vec3 tip = X_RT.translation();
  Vec3 across = X_RT.linear().col(2).cross(tip - X_RC.translation());
  if (!(across.norm() > 1e-9)) across = X_RT.linear().col(0);  // looking down the tool: any side will do
  across.normalize();
  auto off_centre = [&](const Vec3& p_R) {
    camera::Vec2 uv;
    if (camera.ProjectCentred(X_RC.inverse() * p_R, &uv) != camera::ProjectStatus::kOk) return 1e300;
    return uv.norm();
  };
  const double sign = (off_centre(tip + step_m * across) <= off_centre(tip - step_m * across)) != other_side ? 1.0 : -1.0;
  frames::Pose out = X_RT;
  out.translation() = tip + sign * step_m * across;
  return out;
}

PlateView PlateGapPx(const camera::PinholeCamera& camera, const frames::Pose& X_RC, const SpotPattern& pattern, const kinematics::ChainModel& psm, const kinematics::JointRef& q_seed,
                     const frames::Pose& X_RT, const PlateRollParams& params) {
  PlateView gaps;
  gaps.gap_px.fill(kNoGap);
  gaps.radius_px.fill(0.0);
  ik::IkWorkspace ws(psm);
  kinematics::JointVector q(psm.NumJoints());
  const ik::IkStatus st = ik::Solve(psm, ik::IkOptions{}, X_RT, q_seed, ws, q);
  if (!st.converged) return gaps;
  kinematics::ChainData chain(psm);
  if (kinematics::ForwardKinematics(psm, q, chain) != kinematics::KinematicsStatus::kOk) return gaps;
  const frames::Pose X_CR = X_RC.inverse();
  const int n = psm.NumJoints();
  // The instrument as the endoscope sees it: shaft from the RCM (R's origin) to the wrist pitch axis, the wrist
  // to the yaw axis, the jaw to the tip (the last two link frames and the tool frame).
  const Vec3 rcm = X_CR.translation();
  const Vec3 wrist = X_CR * chain.X_BL[static_cast<size_t>(n - 2)].translation();
  const Vec3 yaw = X_CR * chain.X_BL[static_cast<size_t>(n - 1)].translation();
  const Vec3 tip = X_CR * chain.X_BT.translation();
  const frames::Pose X_CT = X_CR * chain.X_BT;

  for (size_t i = 0; i < 4; ++i) {
    const Vec3 c(pattern.corners_m[i].x(), pattern.corners_m[i].y(), -pattern.told_marker_height_m);
    Disc d;
    if (!SphereDisc(camera, X_CT * c, pattern.sphere_radius_m, &d)) continue;
    double g = CylinderGapPx(camera, d, rcm, wrist, params.shaft_radius_m);
    g = std::min(g, CylinderGapPx(camera, d, wrist, yaw, params.shaft_radius_m));
    g = std::min(g, CylinderGapPx(camera, d, yaw, tip, params.shaft_radius_m / 3.0));
    gaps.gap_px[i] = g;
    gaps.radius_px[i] = d.r_px;
  }
  return gaps;
}

PlateRollChoice ChoosePlateRoll(const camera::PinholeCamera& camera, const frames::Pose& X_RC,
                                const frames::Pose& X_CS, const SpotPattern& pattern,
                                const kinematics::ChainModel& psm, const kinematics::JointRef& q_seed,
                                const PlateRollParams& params) {
  PlateRollChoice out;
  const int n = std::max(1, params.candidates);
  // Candidates by distance from the spot frame's roll: 0, +d, -d, +2d, ..., ranked by what the camera can do with
  // the plate's image: (3) all four spheres clear; (2) three clear and the fourth wholly hidden (the camera
  // tracks the plate through one lost sphere, and no cut blob pulls at it); (1) three clear; (0) the rest. The
  // nearest of the best rank wins; within rank 0, the widest smallest gap.
  int best_rank = -1;
  double best_roll = 0.0, best_gap = kNoGap;
  int best_clear = 0;
  for (int k = 0; k < n; ++k) {
    const int step = (k + 1) / 2;
    const double roll = (k % 2 == 1 ? 1.0 : -1.0) * 2.0 * M_PI * step / n;
    if (std::abs(roll) > M_PI + 1e-12) continue;
    if (std::isfinite(params.avoid_rad) &&
        std::abs(std::remainder(roll - params.avoid_rad, 2.0 * M_PI)) < params.avoid_within_rad) {
      continue;
    }
    // At touchdown and on the last centimetre of the approach along the normal.
    PlateView v = PlateGapPx(camera, X_RC, pattern, psm, q_seed, X_RC * RollAboutZ(X_CS, roll), params);
    for (double lift : {0.004, 0.010}) {
      const PlateView above = PlateGapPx(camera, X_RC, pattern, psm, q_seed,
                                         X_RC * RollAboutZ(X_CS, roll) * Eigen::Translation3d(0.0, 0.0, -lift), params);
      for (size_t i = 0; i < 4; ++i) v.gap_px[i] = std::min(v.gap_px[i], above.gap_px[i]);
    }
    const double smallest = *std::min_element(v.gap_px.begin(), v.gap_px.end());
    if (k == 0) out.gap_at_zero_px = smallest;
    int clear = 0, hidden = 0, placed = 0;
    for (size_t i = 0; i < 4; ++i) {
      if (v.gap_px[i] == kNoGap) continue;
      ++placed;
      if (v.gap_px[i] >= params.clear_px) ++clear;
      if (v.gap_px[i] <= -2.0 * v.radius_px[i]) ++hidden;
    }
    if (placed < 4) continue;
    if (k == 0 && smallest >= params.keep_px) {  // the spot frame's own roll is seen whole: keep it
      out.ok = true;
      out.roll_rad = 0.0;
      out.gap_px = smallest;
      out.clear_spheres = clear;
      return out;
    }
    const int rank = clear == 4 ? 3 : (clear == 3 && hidden == 1) ? 2 : clear == 3 ? 1 : 0;
    if (rank > best_rank || (rank == 0 && best_rank == 0 && smallest > best_gap)) {
      best_rank = rank;
      best_roll = roll;
      best_gap = smallest;
      best_clear = clear;
    }
  }
  if (best_rank < 0) return out;
  out.ok = true;
  out.roll_rad = best_roll;
  out.gap_px = best_gap;
  out.clear_spheres = best_clear;
  return out;
}

}  // namespace hfv::control
