#include "config/system_config.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <cmath>
#include <set>

#include "frames/frames.hpp"

namespace hfv::config {
namespace {

// Numbers in messages: 10 significant digits, enough to tell a value from a limit, short for computed ones.
std::string N(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.10g", v);
  return buffer;
}
std::string At(const std::string& path, int i) { return path + "[" + std::to_string(i) + "]"; }

// docs/METHOD.md §Gain: the bar covers skin stiffness 200-2000 N/m; stiffness-dependent checks hold over that range as
// well as at the configured value.
constexpr double kBarStiffnessMinNPerM = 200.0;
constexpr double kBarStiffnessMaxNPerM = 2000.0;

bool IsPrismatic(const DhJoint& j) { return j.type() == PRISMATIC; }

void CheckPose(const Pose& pose, const std::string& path, IssueList& issues) {
  if (pose.has_quaternion()) {
    const Quaternion& q = pose.quaternion();
    const double norm = std::sqrt(q.x() * q.x() + q.y() * q.y() + q.z() * q.z() + q.w() * q.w());
    if (std::abs(norm - 1.0) > 1e-3) {
      issues.Add(path + ".quaternion", "= norm " + N(norm) + ": expected a unit quaternion (norm 1 within 1e-3)");
    }
  }
  if (pose.has_matrix()) {
    Eigen::Matrix3d R;
    for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = pose.matrix().row_major(i);
    const double orth = (R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    const double det = R.determinant();
    if (orth > 1e-6 || det < 0) {
      issues.Add(path + ".matrix", "= max |R R^T - I| " + N(orth) + ", det " + N(det) +
                                       ": expected a rotation (orthonormal within 1e-6, det +1)");
    }
  }
}

void CheckJointTable(const google::protobuf::RepeatedPtrField<DhJoint>& joints, const std::string& path,
                     IssueList& issues) {
  std::set<std::string> names;
  for (int i = 0; i < joints.size(); ++i) {
    const DhJoint& j = joints[i];
    const std::string p = At(path, i);
    if (!names.insert(j.name()).second) issues.Add(p + ".name", "= \"" + j.name() + "\": duplicate joint name");
    if (!(j.lower() < j.upper())) {
      issues.Add(p + ".upper", "= " + N(j.upper()) + ": must be above lower = " + N(j.lower()));
    }
    if (IsPrismatic(j)) {
      if (std::abs(j.lower()) > 1 || std::abs(j.upper()) > 1) {
        issues.Add(p + ".lower", "= " + N(j.lower()) + ", upper = " + N(j.upper()) +
                                     ": a prismatic joint's limits are in m, expected within [-1, 1] m");
      }
      if (j.velocity_limit_per_s() > 2) {
        issues.Add(p + ".velocity_limit_per_s",
                   "= " + N(j.velocity_limit_per_s()) + ": a prismatic joint's cap is in m/s, expected <= 2 m/s");
      }
    }
  }
}

// values[i] within joints[i]'s limits; the count must match the table.
void CheckJointValues(const google::protobuf::RepeatedField<double>& values,
                      const google::protobuf::RepeatedPtrField<DhJoint>& joints, const std::string& path,
                      const std::string& table_path, IssueList& issues) {
  if (values.size() != joints.size()) {
    issues.Add(path, "has " + std::to_string(values.size()) + " values, expected one per joint of " + table_path +
                         " (" + std::to_string(joints.size()) + ")");
    return;
  }
  for (int i = 0; i < values.size(); ++i) {
    const DhJoint& j = joints[i];
    if (values[i] < j.lower() || values[i] > j.upper()) {
      issues.Add(At(path, i), "= " + N(values[i]) + ": outside the limits of joint " + j.name() + " [" +
                                  N(j.lower()) + ", " + N(j.upper()) + "] " + (IsPrismatic(j) ? "m" : "rad"));
    }
  }
}

void CheckLandmarks(const System& s, IssueList& issues) {
  const Landmarks& lm = s.landmarks();
  const auto corners = CornerPoints(lm);
  const double r = lm.sphere_radius_m();
  double diameter = 0;
  for (size_t i = 0; i < corners.size(); ++i) {
    for (size_t k = i + 1; k < corners.size(); ++k) {
      const double d = (corners[i] - corners[k]).norm();
      diameter = std::max(diameter, d);
      if (d < 2 * r + 1e-3) {
        issues.Add(At("landmarks.corners", static_cast<int>(k)),
                   "= " + N(d) + " m from corner " + std::to_string(i) +
                       ": corners must be at least 2 sphere radii + 1 mm apart (" + N(2 * r + 1e-3) + " m)");
      }
    }
    const double shaft_clearance = s.psm().shaft_diameter_m() / 2 + r;
    if (corners[i].norm() < shaft_clearance) {
      issues.Add(At("landmarks.corners", static_cast<int>(i)),
                 "= " + N(corners[i].norm()) + " m from the tool axis: expected >= shaft radius + sphere radius = " +
                     N(shaft_clearance) + " m (the plate is wider than the shaft)");
    }
  }
  if (diameter < 0.005 || diameter > 0.03) {
    issues.Add("landmarks.corners", "= " + N(diameter) + " m across: expected a quadrilateral 5-30 mm across (about 12 mm)");
  }
  const double asym = QuadrilateralAsymmetry(corners);
  if (asym < kMinQuadrilateralAsymmetryM) {
    issues.Add("landmarks.corners", "= asymmetry " + N(asym) + " m: the quadrilateral is (nearly) symmetric, its " +
                                        "corner order would be ambiguous; expected every reordering to change a " +
                                        "corner distance by >= " + N(kMinQuadrilateralAsymmetryM) + " m");
  }
  // The plate sits higher than the deepest expected penetration (f_d / k at the configured stiffness) plus a
  // 2 mm height error plus the sphere radius, so the landmarks never touch the skin. Softer skins of the range
  // the bar covers are a warning (SystemWarnings), not a refusal: this scene is what runs.
  const double needed = s.task().f_d_n() / s.skin().stiffness_n_per_m() + 0.002 + r;
  if (lm.marker_height_m() <= needed) {
    issues.Add("landmarks.marker_height_m", "= " + N(lm.marker_height_m()) + ": expected > f_d / k + 2 mm + radius = " +
                                                N(needed) + " m at the configured k = " +
                                                N(s.skin().stiffness_n_per_m()) + " N/m");
  }
  // If contact is never detected the integral law's creep stops max_force_offset_m past the visual target: the
  // landmark spheres must still be above the skin then.
  const double offset = s.controller().max_force_offset_m();
  if (!(offset < lm.marker_height_m() - r)) {
    issues.Add("controller.max_force_offset_m", "= " + N(offset) + ": expected < landmarks.marker_height_m - " +
                                                    "landmarks.sphere_radius_m = " + N(lm.marker_height_m() - r) +
                                                    " m, or the landmark plate could end under the skin if contact " +
                                                    "is never detected");
  }
}

void CheckSpots(const System& s, IssueList& issues) {
  const auto frames = SpotFrames(s.spots(), s.skin());
  const std::string list_path =
      s.spots().has_line() ? "spots.line" : s.spots().has_arc() ? "spots.arc" : "spots.list.centres";
  const surface::Surface surf(SkinSurface(s.skin()));
  if (frames.size() > 16) {  // idl kMaxSpots
    issues.Add(list_path, "has " + std::to_string(frames.size()) + " spots, expected at most 16");
  }
  const auto corners = CornerPoints(s.landmarks());
  const double r = s.landmarks().sphere_radius_m();
  const Skin& skin = s.skin();
  // Skin quartet corners of every spot in W.
  std::vector<std::vector<Eigen::Vector3d>> quartets;
  for (const auto& X_WS : frames) {
    std::vector<Eigen::Vector3d> q;
    for (const auto& c : corners) {
      const surface::Closest on = surf.Nearest(X_WS * c);  // the sphere rests on the surface there
      q.push_back(on.ok ? on.point_W : Eigen::Vector3d(X_WS * c));
    }
    quartets.push_back(q);
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    const Eigen::Vector3d p = frames[i].translation();
    const std::string path = s.spots().has_list() ? At("spots.list.centres", static_cast<int>(i)) : list_path;
    if (!surf.Above(p.x(), p.y()).ok) {
      issues.Add(path, "= spot " + std::to_string(i) + " at (" + N(p.x()) + ", " + N(p.y()) +
                           ") m: not above the skin's surface (beyond the cylinder's side)");
    }
    bool inside = true;
    for (const auto& c : quartets[i]) {
      inside = inside && std::abs(c.x() - skin.centre().x_m()) + r <= skin.size_x_m() / 2 &&
               std::abs(c.y() - skin.centre().y_m()) + r <= skin.size_y_m() / 2;
    }
    if (!inside) {
      issues.Add(path, "= spot " + std::to_string(i) + " at (" + N(p.x()) + ", " + N(p.y()) +
                           ") m: its quartet is not inside the skin top (centre (" + N(skin.centre().x_m()) + ", " +
                           N(skin.centre().y_m()) + "), size " + N(skin.size_x_m()) + " x " + N(skin.size_y_m()) + " m)");
    }
    for (size_t k = 0; k < i; ++k) {
      double closest = INFINITY;
      for (const auto& a : quartets[i]) {
        for (const auto& b : quartets[k]) closest = std::min(closest, (a - b).norm());
      }
      if (closest < 2 * r + 1e-3) {
        issues.Add(path, "= spots " + std::to_string(k) + " and " + std::to_string(i) + ": landmarks of their " +
                             "quartets are " + N(closest) + " m apart, expected >= 2 sphere radii + 1 mm (" +
                             N(2 * r + 1e-3) + " m) so that spots stay distinguishable");
      }
    }
  }
  if (s.task().spots_to_visit() > frames.size()) {
    issues.Add("task.spots_to_visit", "= " + std::to_string(s.task().spots_to_visit()) + ": the layout has only " +
                                          std::to_string(frames.size()) + " spots");
  }
}

void CheckController(const System& s, IssueList& issues) {
  const Controller& c = s.controller();
  const double k = s.skin().stiffness_n_per_m();
  const double c_z = c.compliance_c_s(2);
  // INTEGRAL mode always acts along the sensor z axis (hfv::control::HybridLaw) and ignores C_S, so no entry of
  // compliance_c_s is required there.
  if (c.force_mode() == INTEGRAL) {
    if (s.task().f_d_n() <= 0) {
      issues.Add("task.f_d_n", "= " + N(s.task().f_d_n()) + ": INTEGRAL force mode needs f_d > 0 (contact detection "
                                                              "is a fraction of f_d)");
    }
    // The loop gain grows with k: check the configured skin and the stiffest of the bar's range.
    for (const double kk : {k, kBarStiffnessMaxNPerM}) {
      const double g = c.integral_gain_m_per_n() * kk;
      if (g >= 2) {
        issues.Add("controller.integral_gain_m_per_n", "= " + N(c.integral_gain_m_per_n()) + ": loop gain " +
                                                           "integral_gain * k = " + N(g) + " at skin k = " + N(kk) +
                                                           " N/m is unstable, expected < 2 (<= 0.5 for no overshoot)" +
                                                           (kk == k ? "" : "; the bar's range is 200-2000 N/m"));
        break;
      }
    }
  }
  // The library requires the offset bound to cover the approach zone (the creep must pass the visual target).
  if (c.max_force_offset_m() < c.approach_zone_m()) {
    issues.Add("controller.max_force_offset_m", "= " + N(c.max_force_offset_m()) + ": expected >= " +
                                                    "controller.approach_zone_m = " + N(c.approach_zone_m()) + " m");
  }
  if (c.force_mode() == PROPORTIONAL && s.ik().mode() == CONVERGE) {
    // docs/METHOD.md §Gain: with a converged IK, z(n+1) = z(n) + K_z (C_z f_d - (1 + C_z k) z(n)), g = K_z (1 + C_z k).
    // Checked at the configured k and at the stiffest of the bar's range.
    for (const double kk : {k, kBarStiffnessMaxNPerM}) {
      const double g = c.k_t(2) * (1 + c_z * kk);
      if (g >= 2) {
        issues.Add("controller.k_t[2]", "= " + N(c.k_t(2)) + ": tool-axis loop gain K_z (1 + C_z k) = " + N(g) +
                                            " with C_z = " + N(c_z) + " m/N, k = " + N(kk) +
                                            " N/m is unstable, expected < 2 (<= 0.5 for peak <= 1.2 f_d)" +
                                            (kk == k ? "" : "; the bar's range is 200-2000 N/m"));
        break;
      }
    }
  }
}

}  // namespace

Eigen::Isometry3d ToIsometry(const Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(pose.position().x_m(), pose.position().y_m(), pose.position().z_m());
  if (pose.has_rpy()) {
    X.linear() = frames::FromPositionRpy(Eigen::Vector3d::Zero(),
                                         Eigen::Vector3d(pose.rpy().roll_rad(), pose.rpy().pitch_rad(), pose.rpy().yaw_rad()))
                     .linear();
  } else if (pose.has_quaternion()) {
    const Quaternion& q = pose.quaternion();
    X.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  } else if (pose.has_matrix()) {
    Eigen::Matrix3d R;
    for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = pose.matrix().row_major(i);
    X.linear() = R;
  }
  return X;
}

std::vector<std::string> SystemWarnings(const System& s) {
  std::vector<std::string> out;
  const double r = s.landmarks().sphere_radius_m();
  const double needed = s.task().f_d_n() / kBarStiffnessMinNPerM + 0.002 + r;
  if (s.landmarks().marker_height_m() <= needed) {
    out.push_back("landmarks.marker_height_m = " + N(s.landmarks().marker_height_m()) +
                  ": on a skin as soft as " + N(kBarStiffnessMinNPerM) + " N/m, f_d / k + 2 mm + radius = " +
                  N(needed) + " m would reach it (this scene's " + N(s.skin().stiffness_n_per_m()) +
                  " N/m is fine)");
  }
  return out;
}

surface::SurfaceParameters SkinSurface(const Skin& skin) {
  surface::SurfaceParameters p;
  p.ref_x_m = skin.centre().x_m();
  p.ref_y_m = skin.centre().y_m();
  if (skin.has_cylinder()) {
    p.shape = surface::Shape::kCylinder;
    p.radius_m = skin.cylinder().radius_m();
    p.axis_azimuth_rad = skin.cylinder().axis_azimuth_rad();
    p.ref_z_m = skin.cylinder().crest_height_m();
  } else if (skin.has_height_field()) {
    p.shape = surface::Shape::kHeightField;
    p.ref_z_m = skin.height_field().base_height_m();
    p.num_bumps = std::min(skin.height_field().bumps_size(), surface::kMaxBumps);
    for (int i = 0; i < p.num_bumps; ++i) {
      const SkinBump& b = skin.height_field().bumps(i);
      p.bumps[static_cast<size_t>(i)] = {b.centre().x_m(), b.centre().y_m(), b.amplitude_m(), b.width_m()};
    }
  } else {
    p.shape = surface::Shape::kPlane;
    p.tilt_rad = skin.plane().tilt_rad();
    p.tilt_azimuth_rad = skin.plane().tilt_azimuth_rad();
    p.ref_z_m = skin.plane().height_m();
  }
  return p;
}

namespace {

// The layout's x-y points and the heading turn of the suture line at each (see SpotLayout).
void LayoutPoints(const SpotLayout& layout, std::vector<Eigen::Vector2d>* points, std::vector<double>* turns) {
  if (layout.has_line()) {
    const SpotLine& line = layout.line();
    const Eigen::Vector2d dir(std::cos(line.direction_rad()), std::sin(line.direction_rad()));
    const Eigen::Vector2d mid(line.centre().x_m(), line.centre().y_m());
    const int n = static_cast<int>(line.count());
    for (int i = 0; i < n; ++i) {
      points->push_back(mid + (i - 0.5 * (n - 1)) * line.spacing_m() * dir);
      turns->push_back(0.0);
    }
  } else if (layout.has_arc()) {
    const SpotArc& arc = layout.arc();
    const int n = static_cast<int>(arc.count());
    const double step = arc.spacing_m() / arc.radius_m();
    const double mid = arc.start_angle_rad() + 0.5 * (n - 1) * step;
    for (int i = 0; i < n; ++i) {
      const double a = arc.start_angle_rad() + i * step;
      points->emplace_back(arc.centre().x_m() + arc.radius_m() * std::cos(a),
                           arc.centre().y_m() + arc.radius_m() * std::sin(a));
      turns->push_back(a - mid);
    }
  } else {
    for (const Point2& p : layout.list().centres()) {
      points->emplace_back(p.x_m(), p.y_m());
      turns->push_back(0.0);
    }
  }
}

}  // namespace

size_t SpotCount(const SpotLayout& layout) {
  std::vector<Eigen::Vector2d> points;
  std::vector<double> turns;
  LayoutPoints(layout, &points, &turns);
  return points.size();
}

std::vector<Eigen::Isometry3d> SpotFrames(const SpotLayout& layout, const Skin& skin) {
  std::vector<Eigen::Vector2d> points;
  std::vector<double> turns;
  LayoutPoints(layout, &points, &turns);
  const surface::Surface surf(SkinSurface(skin));
  std::vector<Eigen::Isometry3d> out;
  for (size_t i = 0; i < points.size(); ++i) {
    const surface::SurfacePoint sp = surf.Above(points[i].x(), points[i].y());
    const double yaw = layout.tool_yaw_rad() + turns[i];
    const Eigen::Vector3d z = -sp.normal_W;
    const Eigen::Vector3d x = surf.TangentAlong(points[i].x(), points[i].y(), std::cos(yaw), std::sin(yaw));
    Eigen::Matrix3d R;
    R << x, z.cross(x), z;
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = R;
    X.translation() = sp.ok ? sp.point_W : Eigen::Vector3d(points[i].x(), points[i].y(), 0.0);
    out.push_back(X);
  }
  return out;
}

std::vector<Eigen::Vector3d> CornerPoints(const Landmarks& landmarks) {
  std::vector<Eigen::Vector3d> out;
  for (const Point2& p : landmarks.corners()) out.emplace_back(p.x_m(), p.y_m(), 0);
  return out;
}

double QuadrilateralAsymmetry(const std::vector<Eigen::Vector3d>& corners) {
  if (corners.size() != 4) return 0;
  std::array<int, 4> perm{0, 1, 2, 3};
  double best = INFINITY;
  while (std::next_permutation(perm.begin(), perm.end())) {  // skips the identity, visits the other 23
    double worst = 0;
    for (int i = 0; i < 4; ++i) {
      for (int k = i + 1; k < 4; ++k) {
        const double d = (corners[i] - corners[k]).norm();
        const double dp = (corners[perm[i]] - corners[perm[k]]).norm();
        worst = std::max(worst, std::abs(d - dp));
      }
    }
    best = std::min(best, worst);
  }
  return best;
}

void CheckSystem(const System& s, IssueList& issues) {
  // Poses.
  CheckPose(s.psm().x_wr(), "psm.x_wr", issues);
  CheckPose(s.psm().x_6t(), "psm.x_6t", issues);
  CheckPose(s.ecm().x_we(), "ecm.x_we", issues);
  CheckPose(s.ecm().x_kc(), "ecm.x_kc", issues);
  CheckPose(s.ecm().told_camera_error(), "ecm.told_camera_error", issues);
  if (s.home().has_x_rt()) CheckPose(s.home().x_rt(), "home.x_rt", issues);

  // Joint tables and held values.
  CheckJointTable(s.psm().joints(), "psm.joints", issues);
  CheckJointTable(s.ecm().joints(), "ecm.joints", issues);
  const JawJoint& jaw = s.psm().jaw();
  if (!(jaw.lower_rad() < jaw.upper_rad())) {
    issues.Add("psm.jaw.upper_rad", "= " + N(jaw.upper_rad()) + ": must be above lower_rad = " + N(jaw.lower_rad()));
  } else if (jaw.position_rad() < jaw.lower_rad() || jaw.position_rad() > jaw.upper_rad()) {
    issues.Add("psm.jaw.position_rad", "= " + N(jaw.position_rad()) + ": outside [" + N(jaw.lower_rad()) + ", " +
                                           N(jaw.upper_rad()) + "] rad");
  }
  CheckJointValues(s.ecm().joint_positions(), s.ecm().joints(), "ecm.joint_positions", "ecm.joints", issues);
  int prismatic = -1;
  for (int i = 0; i < s.psm().joints_size(); ++i) {
    if (IsPrismatic(s.psm().joints(i))) prismatic = i;
  }
  if (prismatic >= 0 && s.psm().working_insertion_min_m() >= s.psm().joints(prismatic).upper()) {
    issues.Add("psm.working_insertion_min_m", "= " + N(s.psm().working_insertion_min_m()) +
                                                  ": must be below the insertion limit " +
                                                  N(s.psm().joints(prismatic).upper()) + " m");
  }
  if (s.home().has_joint_positions()) {
    const auto& q = s.home().joint_positions().q();
    CheckJointValues(q, s.psm().joints(), "home.joint_positions.q", "psm.joints", issues);
    if (q.size() == s.psm().joints_size() && prismatic >= 0 && q[prismatic] < s.psm().working_insertion_min_m()) {
      issues.Add(At("home.joint_positions.q", prismatic),
                 "= " + N(q[prismatic]) + ": insertion below psm.working_insertion_min_m = " +
                     N(s.psm().working_insertion_min_m()) + " m (near the wrist singularity)");
    }
  }

  // Camera.
  const Camera& cam = s.camera();
  if (cam.cx_px() >= cam.width_px()) {
    issues.Add("camera.cx_px", "= " + N(cam.cx_px()) + ": expected inside the image width " + std::to_string(cam.width_px()) + " px");
  }
  if (cam.cy_px() >= cam.height_px()) {
    issues.Add("camera.cy_px", "= " + N(cam.cy_px()) + ": expected inside the image height " + std::to_string(cam.height_px()) + " px");
  }
  if (cam.noise_sigma_grey() > 0.0 && cam.noise_sigma_grey() < 0.5) {
    issues.Add("camera.noise_sigma_grey", "= " + N(cam.noise_sigma_grey()) +
                                              ": expected 0 (no noise) or at least 0.5 grey levels (the renderer's range)");
  }
  if (!(cam.near_clip_m() < cam.far_clip_m())) {
    issues.Add("camera.far_clip_m", "= " + N(cam.far_clip_m()) + ": must be beyond near_clip_m = " + N(cam.near_clip_m()));
  }

  // Forces: f_d < f_warn < f_max, and a sensor that can see f_max.
  const Task& t = s.task();
  if (!(t.f_d_n() < t.f_warn_n())) {
    issues.Add("task.f_d_n", "= " + N(t.f_d_n()) + ": expected f_d_n < f_warn_n = " + N(t.f_warn_n()) + " N");
  }
  if (!(t.f_warn_n() < t.f_max_n())) {
    issues.Add("task.f_warn_n", "= " + N(t.f_warn_n()) + ": expected f_warn_n < f_max_n = " + N(t.f_max_n()) + " N");
  }
  if (!(t.f_d_n() < t.f_max_n())) {
    issues.Add("task.f_d_n", "= " + N(t.f_d_n()) + ": expected f_d_n < f_max_n = " + N(t.f_max_n()) + " N");
  }
  const ForceSensor& fs = s.force_sensor();
  if (fs.saturation_force_n() <= t.f_max_n()) {
    issues.Add("force_sensor.saturation_force_n", "= " + N(fs.saturation_force_n()) +
                                                      ": the sensor must measure beyond task.f_max_n = " + N(t.f_max_n()) + " N");
  }
  if (fs.filter_cutoff_hz() >= fs.rate_hz() / 2) {
    issues.Add("force_sensor.filter_cutoff_hz", "= " + N(fs.filter_cutoff_hz()) + ": expected below the Nyquist rate " +
                                                    N(fs.rate_hz() / 2) + " Hz");
  }
  if (fs.tare_window_s() * fs.rate_hz() < 1) {
    issues.Add("force_sensor.tare_window_s", "= " + N(fs.tare_window_s()) + ": shorter than one sample (" +
                                                 N(1 / fs.rate_hz()) + " s)");
  }

  // Scene.
  CheckLandmarks(s, issues);
  CheckSpots(s, issues);

  // Control.
  CheckController(s, issues);

  // Clock.
  const Sim& sim = s.sim();
  const double tick_s = sim.physics_step_s() * sim.steps_per_tick();
  if (sim.watchdog_s() <= tick_s) {
    issues.Add("sim.watchdog_s", "= " + N(sim.watchdog_s()) + ": expected longer than one tick (" + N(tick_s) +
                                     " s), or the arm holds between commands");
  }
  if (!(sim.force_guard_n() > t.f_d_n() && sim.force_guard_n() < t.f_max_n())) {
    issues.Add("sim.force_guard_n", "= " + N(sim.force_guard_n()) + ": expected between task.f_d_n = " + N(t.f_d_n()) +
                                        " N (or contact itself is refused) and task.f_max_n = " + N(t.f_max_n()) +
                                        " N (the guard acts before f_max)");
  }
  if (sim.force_guard_horizon_s() < tick_s - 1e-12) {
    issues.Add("sim.force_guard_horizon_s", "= " + N(sim.force_guard_horizon_s()) + ": expected at least one tick (" +
                                                N(tick_s) + " s), or one tick's command can pass the guard level");
  }
  for (int i = 0; i < sim.inject_occlusion_size(); ++i) {
    const auto& lm = sim.inject_occlusion(i).landmark();
    std::set<uint32_t> seen;
    for (int k = 0; k < lm.size(); ++k) {
      if (!seen.insert(lm[k]).second) {
        issues.Add(At(At("sim.inject_occlusion", i) + ".landmark", k),
                   "= " + std::to_string(lm[k]) + ": listed twice");
      }
    }
  }
  if (fs.rate_hz() * sim.physics_step_s() > 1 + 1e-9) {
    issues.Add("force_sensor.rate_hz", "= " + N(fs.rate_hz()) + ": faster than the physics (" +
                                           N(1 / sim.physics_step_s()) + " Hz); expected <= 1 / sim.physics_step_s");
  }
  if (s.skin().contact_model() == BULLET_CONTACT) {
    const double deepest = t.f_max_n() / s.skin().stiffness_n_per_m();
    if (0.8 * sim.tip_collision_radius_m() < deepest) {
      issues.Add("sim.tip_collision_radius_m", "= " + N(sim.tip_collision_radius_m()) + ": with BULLET_CONTACT the " +
                                                   "penetration f_max / k = " + N(deepest) +
                                                   " m must stay below 0.8 of the tip radius");
    }
  }

  // DDS.
  const std::string& rig = s.dds().rig_id();
  if (!std::all_of(rig.begin(), rig.end(), [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; })) {
    issues.Add("dds.rig_id", "= \"" + rig + "\": expected letters, digits and '_' only");
  }
  const std::string& xml = s.dds().profiles_file();
  if (xml.size() < 4 || xml.compare(xml.size() - 4, 4, ".xml") != 0) {
    issues.Add("dds.profiles_file", "= \"" + xml + "\": expected a Fast DDS XML profiles file (*.xml)");
  }
}

namespace {
void CheckSystemMessage(const google::protobuf::Message& m, IssueList& issues) {
  CheckSystem(static_cast<const System&>(m), issues);
}
}  // namespace

System LoadSystemConfig(const std::string& path) { return LoadTextProto<System>(path, CheckSystemMessage); }

System ParseSystemConfig(const std::string& text, const std::string& file_name) {
  System system;
  ParseTextProto(text, file_name, &system, CheckSystemMessage);
  return system;
}

void ValidateSystemOrThrow(const System& system, const std::string& origin) {
  IssueList issues;
  ValidateAgainstSchema(system, issues);
  if (issues.Empty()) CheckSystem(system, issues);
  if (!issues.Empty()) throw ConfigError(origin, issues.Issues());
}

}  // namespace hfv::config
