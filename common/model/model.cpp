#include "model/model.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <utility>

#include "model/ecm_params.hpp"

namespace hfv::model {
namespace {

using config::System;

std::string Origin(const System& s) { return "profile '" + s.name() + "'"; }

[[noreturn]] void Fail(const System& s, const std::string& path, const std::string& message) {
  throw config::ConfigError(Origin(s), {config::Issue{0, 0, path, message}});
}

std::string Number(double v) { return config::FormatNumber(v); }

std::string Short(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3g", v);
  return buffer;
}

// One library field and the config field it comes from. indexed: the library field is a vector whose index
// maps one to one onto the config's repeated field.
struct FieldMap {
  const char* library;
  const char* config;
  bool indexed;
};

// Finds which library field a library error message names (the first name in the message that follows ' ' or
// '.' and is followed by ' ', '[' or '='; the longest at the same place), and rethrows it as a ConfigError on
// the config field.
[[noreturn]] void Translate(const System& s, const std::string& what, const char* library,
                            std::initializer_list<FieldMap> map, const std::string& fallback_path) {
  const FieldMap* best = nullptr;
  size_t best_pos = std::string::npos, best_end = 0;
  for (const FieldMap& m : map) {
    const size_t len = std::strlen(m.library);
    for (size_t pos = what.find(m.library); pos != std::string::npos; pos = what.find(m.library, pos + 1)) {
      const bool starts = pos >= 1 && (what[pos - 1] == '.' || what[pos - 1] == ' ');
      const size_t end = pos + len;
      const bool ends = end < what.size() && (what[end] == ' ' || what[end] == '[' || what[end] == '=');
      if (starts && ends &&
          (best == nullptr || pos < best_pos || (pos == best_pos && len > std::strlen(best->library)))) {
        best = &m;
        best_pos = pos;
        best_end = end;
      }
    }
  }
  std::string path = fallback_path;
  if (best != nullptr) {
    path = best->config;
    if (best->indexed && best_end < what.size() && what[best_end] == '[') {
      const size_t close = what.find(']', best_end);
      if (close != std::string::npos) path += what.substr(best_end, close - best_end + 1);
    }
  }
  Fail(s, path, std::string("rejected by ") + library + ": " + what);
}

// ----- kinematics -----

kinematics::DhJoint ToDhJoint(const System& s, const config::DhJoint& j, const std::string& path) {
  kinematics::DhJoint out;
  out.name = j.name();
  out.type = j.type() == config::PRISMATIC ? kinematics::JointType::kPrismatic : kinematics::JointType::kRevolute;
  out.alpha_rad = j.alpha_rad();
  out.a_m = j.a_m();
  out.theta_rad = 0.0;
  out.d_m = j.d_m();
  out.offset = j.offset();
  out.lower = j.lower();
  out.upper = j.upper();
  out.velocity_max = j.velocity_limit_per_s();
  if (out.type == kinematics::JointType::kPrismatic && j.d_m() != 0.0) {
    Fail(s, path + ".d_m",
         "= " + Number(j.d_m()) +
             ": a prismatic joint's fixed d is its offset (d = q + offset in hfv::kinematics), expected 0 (add it to "
             "offset)");
  }
  return out;
}

// Builds the ChainModel (which validates) and maps its errors onto the config section.
kinematics::ChainModel BuildChain(const System& s, kinematics::ChainParameters p, const std::string& section,
                                  const std::string& tool_path) {
  try {
    return kinematics::ChainModel(std::move(p));
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    std::string path = section;
    const size_t joint = what.find(": joint ");
    if (what.find("X_NT") != std::string::npos) {
      path = tool_path;
    } else if (what.find(": jaw") != std::string::npos) {
      path = section + ".jaw";
    } else if (joint != std::string::npos) {
      const int number = std::atoi(what.c_str() + joint + 8);
      path = section + ".joints[" + std::to_string(number - 1) + "]";
      static const std::pair<const char*, const char*> kFields[] = {
          {"alpha_rad", "alpha_rad"}, {"a_m", "a_m"},     {"d_m", "d_m"},     {"offset", "offset"},
          {"lower", "lower"},         {"upper", "upper"}, {"velocity_max", "velocity_limit_per_s"},
          {"name", "name"}};
      for (const auto& [lib, cfg] : kFields) {
        if (what.find(std::string(": ") + lib + " ") != std::string::npos) {
          path += std::string(".") + cfg;
          break;
        }
      }
    }
    Fail(s, path, std::string("rejected by hfv::kinematics: ") + what);
  }
}

kinematics::JointVector ToJointVector(const google::protobuf::RepeatedField<double>& values) {
  kinematics::JointVector q(values.size());
  for (int i = 0; i < values.size(); ++i) q[i] = values[i];
  return q;
}

}  // namespace

kinematics::ChainParameters MakePsmParameters(const System& s) {
  kinematics::ChainParameters p;
  p.name = "psm";
  for (int i = 0; i < s.psm().joints_size(); ++i) {
    p.joints.push_back(ToDhJoint(s, s.psm().joints(i), "psm.joints[" + std::to_string(i) + "]"));
  }
  p.X_NT = config::ToIsometry(s.psm().x_6t());
  p.jaw.present = true;
  p.jaw.name = "jaw";
  p.jaw.lower_rad = s.psm().jaw().lower_rad();
  p.jaw.upper_rad = s.psm().jaw().upper_rad();
  p.jaw.velocity_max_rad_s = s.psm().jaw().velocity_limit_rad_per_s();
  BuildChain(s, p, "psm", "psm.x_6t");  // validates
  return p;
}

kinematics::ChainParameters MakeEcmParameters(const System& s) {
  kinematics::ChainParameters p;
  p.name = "ecm";
  for (int i = 0; i < s.ecm().joints_size(); ++i) {
    p.joints.push_back(ToDhJoint(s, s.ecm().joints(i), "ecm.joints[" + std::to_string(i) + "]"));
  }
  p.X_NT = config::ToIsometry(s.ecm().x_kc());
  BuildChain(s, p, "ecm", "ecm.x_kc");
  return p;
}

kinematics::JointVector MakeEcmJointPositions(const System& s) { return ToJointVector(s.ecm().joint_positions()); }

frames::Pose MakeX_WR(const System& s) { return config::ToIsometry(s.psm().x_wr()); }
frames::Pose MakeX_WE(const System& s) { return config::ToIsometry(s.ecm().x_we()); }

namespace {
// X_WC = X_WE * FK_ecm(q_ecm), the mount being the ECM chain's tool frame.
frames::Pose CameraPose(const System& s, const kinematics::ChainModel& ecm) {
  const kinematics::JointVector q = MakeEcmJointPositions(s);
  kinematics::ChainData data(ecm);
  const kinematics::KinematicsStatus st = kinematics::ForwardKinematics(ecm, q, data);
  if (st != kinematics::KinematicsStatus::kOk) {
    Fail(s, "ecm.joint_positions", std::string("forward kinematics failed: ") + kinematics::ToString(st));
  }
  return MakeX_WE(s) * data.X_BT;
}
}  // namespace

frames::Pose MakeX_WC(const System& s) {
  return CameraPose(s, BuildChain(s, MakeEcmParameters(s), "ecm", "ecm.x_kc"));
}

camera::Intrinsics MakeIntrinsics(const System& s) {
  const config::Camera& c = s.camera();
  camera::Intrinsics k;
  k.width_px = static_cast<int>(c.width_px());
  k.height_px = static_cast<int>(c.height_px());
  k.fx_px = c.fx_px();
  k.fy_px = c.fy_px();
  k.cx_px = c.cx_px();
  k.cy_px = c.cy_px();
  try {
    camera::ValidateIntrinsics(k);
  } catch (const std::invalid_argument& e) {
    Translate(s, e.what(), "hfv::camera",
              {{"width_px", "camera.width_px", false},
               {"height_px", "camera.height_px", false},
               {"fx_px", "camera.fx_px", false},
               {"fy_px", "camera.fy_px", false},
               {"cx_px", "camera.cx_px", false},
               {"cy_px", "camera.cy_px", false}},
              "camera");
  }
  return k;
}

double MakeTick_s(const System& s) { return s.sim().physics_step_s() * s.sim().steps_per_tick(); }

namespace {

// Where the step limits of both laws come from, for error messages.
constexpr FieldMap kLimitFields[] = {
    {"limits.max_translation_m", "controller.max_translation_step_m", false},
    {"limits.max_rotation_rad", "controller.max_rotation_step_rad", false},
};

control::StepLimits MakeStepLimits(const System& s) {
  control::StepLimits l;
  l.max_translation_m = s.controller().max_translation_step_m();
  l.max_rotation_rad = s.controller().max_rotation_step_rad();
  return l;
}

frames::Vec6 ToVec6(const google::protobuf::RepeatedField<double>& v) {
  frames::Vec6 out;
  for (int i = 0; i < 6; ++i) out[i] = v[i];
  return out;
}

}  // namespace

control::HybridParams MakeHybridParams(const System& s) {
  const config::Controller& c = s.controller();
  control::HybridParams p;
  p.gain_T = ToVec6(c.k_t());
  p.compliance_S = ToVec6(c.compliance_c_s());
  p.f_d_S = frames::Vec6::Zero();
  p.f_d_S[2] = s.task().f_d_n();
  p.X_TS = frames::Pose::Identity();
  switch (c.force_mode()) {
    case config::INTEGRAL:
      p.force_mode = control::ForceMode::kIntegral;
      break;
    case config::PROPORTIONAL:
      p.force_mode = control::ForceMode::kProportional;
      break;
    default:  // NONE: vision only, the proportional law without compliance
      p.force_mode = control::ForceMode::kProportional;
      p.compliance_S.setZero();
      break;
  }
  switch (c.depth_choice()) {
    case config::CURRENT:
      p.depth_choice = camera::DepthChoice::kCurrent;
      break;
    case config::DESIRED:
      p.depth_choice = camera::DepthChoice::kDesired;
      break;
    default:
      p.depth_choice = camera::DepthChoice::kMean;
      break;
  }
  p.pinv_damping = c.pseudo_inverse_damping();
  p.tick_s = MakeTick_s(s);
  p.approach_distance_m = c.approach_zone_m();
  p.approach_speed_mps = c.approach_speed_m_per_s();
  p.approach_start_servo_px = c.approach_start_servo_px();
  p.contact_threshold_ratio = c.contact_threshold_fraction();
  p.contact_threshold_min_n = c.contact_threshold_min_n();
  p.integral_gain_m_per_n = c.integral_gain_m_per_n();
  p.integral_min_loop_gain = c.integral_min_loop_gain();
  p.max_force_offset_m = c.max_force_offset_m();
  p.tilt_gain = c.orientation_gain();
  p.use_sensor_to_camera_transform = c.use_sensor_to_camera_transform();  // false: the parity profile's "no W"
  if (c.line_of_sight_residual_px_size() == 2) {
    p.use_line_of_sight = true;
    p.line_of_sight_from_px = c.line_of_sight_residual_px(0);
    p.line_of_sight_full_px = c.line_of_sight_residual_px(1);
  } else if (c.line_of_sight_residual_px_size() != 0) {
    Fail(s, "controller.line_of_sight_residual_px",
         std::to_string(c.line_of_sight_residual_px_size()) + " values, expected 2 (from, full) or none");
  }
  p.limits = MakeStepLimits(s);
  try {
    control::ValidateHybridParams(p);
  } catch (const std::invalid_argument& e) {
    Translate(s, e.what(), "hfv::control",
              {{"gain_T", "controller.k_t", true},
               {"compliance_S", "controller.compliance_c_s", true},
               {"f_d_S", "task.f_d_n", false},
               {"pinv_damping", "controller.pseudo_inverse_damping", false},
               {"tick_s", "sim.steps_per_tick", false},
               {"approach_distance_m", "controller.approach_zone_m", false},
               {"approach_speed_mps", "controller.approach_speed_m_per_s", false},
               {"approach_start_servo_px", "controller.approach_start_servo_px", false},
               {"contact_threshold_ratio", "controller.contact_threshold_fraction", false},
               {"contact_threshold_min_n", "controller.contact_threshold_min_n", false},
               {"integral_gain_m_per_n", "controller.integral_gain_m_per_n", false},
               {"integral_min_loop_gain", "controller.integral_min_loop_gain", false},
               {"max_force_offset_m", "controller.max_force_offset_m", false},
               {"tilt_gain", "controller.orientation_gain", false},
               {"line_of_sight_from_px", "controller.line_of_sight_residual_px[0]", false},
               {"line_of_sight_full_px", "controller.line_of_sight_residual_px[1]", false},
               kLimitFields[0], kLimitFields[1]},
              "controller");
  }
  return p;
}

control::HomeParams MakeHomeParams(const System& s) {
  control::HomeParams p;
  p.gain_T = ToVec6(s.controller().home_gain_h());
  p.limits = MakeStepLimits(s);
  try {
    control::ValidateHomeParams(p);
  } catch (const std::invalid_argument& e) {
    Translate(s, e.what(), "hfv::control",
              {{"gain_T", "controller.home_gain_h", true}, kLimitFields[0], kLimitFields[1]}, "controller");
  }
  return p;
}

IkConfig MakeIkConfig(const System& s) {
  const config::Ik& c = s.ik();
  IkConfig out;
  out.mode = c.mode() == config::SINGLE_STEP ? IkMode::kSingleStep : IkMode::kConverge;
  out.alpha = ToJointVector(c.alpha());
  ik::IkOptions& o = out.options;
  o.max_iterations = static_cast<int>(c.max_iterations());
  o.tolerance_position_m = c.position_tolerance_m();
  o.tolerance_rotation_rad = c.orientation_tolerance_rad();
  o.rotation_weight_m = c.rotation_weight_m();
  o.singular_value_threshold = c.damping_sigma_threshold();
  o.damping_max = c.damping();
  o.max_step_revolute_rad = c.max_step_rad();
  o.max_step_prismatic_m = c.max_step_m();
  o.displacement_cap_tick_s = c.enforce_velocity_limits() ? MakeTick_s(s) : 0.0;
  if (out.mode == IkMode::kConverge) {
    // ik::Solve takes one scalar gain: the config's per-joint alpha must be uniform.
    for (int i = 1; i < out.alpha.size(); ++i) {
      if (out.alpha[i] != out.alpha[0]) {
        Fail(s, "ik.alpha[" + std::to_string(i) + "]",
             "= " + Number(out.alpha[i]) + ": in CONVERGE mode the solver takes one scalar gain, expected every "
                                           "entry equal to ik.alpha[0] = " + Number(out.alpha[0]));
      }
    }
    o.gain = out.alpha.size() > 0 ? out.alpha[0] : 1.0;
  } else {
    o.gain = 1.0;  // unused by StepOnce, which takes alpha
  }
  if (const char* field = o.FirstInvalidField()) {
    static const std::pair<const char*, const char*> kFields[] = {
        {"max_iterations", "ik.max_iterations"},
        {"tolerance_position_m", "ik.position_tolerance_m"},
        {"tolerance_rotation_rad", "ik.orientation_tolerance_rad"},
        {"gain", "ik.alpha[0]"},
        {"rotation_weight_m", "ik.rotation_weight_m"},
        {"singular_value_threshold", "ik.damping_sigma_threshold"},
        {"damping_max", "ik.damping"},
        {"max_step_revolute_rad", "ik.max_step_rad"},
        {"max_step_prismatic_m", "ik.max_step_m"},
        {"displacement_cap_tick_s", "ik.enforce_velocity_limits"},
    };
    std::string path = "ik";
    for (const auto& [lib, cfg] : kFields) {
      if (std::strcmp(lib, field) == 0) path = cfg;
    }
    std::string what;
    try {
      o.Validate();
    } catch (const std::invalid_argument& e) {
      what = e.what();
    }
    Fail(s, path, "rejected by hfv::ik: " + what);
  }
  return out;
}

std::vector<frames::Pose> MakeSpotFrames(const System& s) { return config::SpotFrames(s.spots(), s.skin()); }

std::array<frames::Vec3, 4> LandmarkGeometry::CornersInTool(double height_m) const {
  std::array<frames::Vec3, 4> out;
  for (size_t i = 0; i < 4; ++i) out[i] = corners_P[i] - frames::Vec3(0.0, 0.0, height_m);
  return out;
}

std::array<frames::Vec3, 4> LandmarkGeometry::SkinCornersInWorld(const frames::Pose& X_WS) const {
  std::array<frames::Vec3, 4> out;
  for (size_t i = 0; i < 4; ++i) out[i] = X_WS * corners_P[i];
  return out;
}

LandmarkGeometry MakeLandmarkGeometry(const System& s) {
  const std::vector<Eigen::Vector3d> corners = config::CornerPoints(s.landmarks());
  if (corners.size() != 4) {
    Fail(s, "landmarks.corners", "has " + std::to_string(corners.size()) + " corners, expected 4");
  }
  LandmarkGeometry g;
  for (size_t i = 0; i < 4; ++i) g.corners_P[i] = corners[i];
  g.sphere_radius_m = s.landmarks().sphere_radius_m();
  g.marker_height_m = s.landmarks().marker_height_m();
  g.told_marker_height_m = s.landmarks().told_marker_height_m();
  return g;
}

TrueScene MakeTrueScene(const System& s, const LandmarkGeometry& landmarks) {
  TrueScene t;
  try {
    t.surface = surface::Surface(config::SkinSurface(s.skin()));
  } catch (const std::invalid_argument& e) {
    Fail(s, "skin", std::string("rejected by hfv::surface: ") + e.what());
  }
  t.X_WS = MakeSpotFrames(s);
  for (const frames::Pose& X_WS : t.X_WS) {
    std::array<frames::Vec3, 4> q;
    for (size_t i = 0; i < 4; ++i) {
      const surface::Closest on = t.surface.Nearest(X_WS * landmarks.corners_P[i]);
      q[i] = on.point_W + landmarks.sphere_radius_m * on.normal_W;
    }
    t.spheres_W.push_back(q);
  }
  return t;
}

namespace {

// The camera must see, for every spot the task visits, the skin quartet and the end-effector quartet with the
// tip on the spot (true and told plate height) and 3 mm above it: a landmark whose image touches the border is
// rejected by the detector, and the task could never converge there (the image paths of an IBVS approach run
// between the home quartet and these, inside the image). Fails naming `spots` with the nearest landmark.
constexpr double kViewMarginPx = 3.0;  // between a landmark's image ellipse and the border

frames::Pose Fk(const kinematics::ChainModel& model, const kinematics::JointVector& q) {
  kinematics::ChainData data(model);
  kinematics::ForwardKinematics(model, q, data);
  return data.X_BT;
}

}  // namespace

bool AimEcmAt(const kinematics::ChainModel& ecm, const frames::Pose& X_WE, kinematics::JointVector q,
              const frames::Vec3& p_W, kinematics::JointVector* out) {
  kinematics::ChainData data(ecm);
  const frames::Vec3 p_E = X_WE.inverse() * p_W;
  auto error = [&](const kinematics::JointVector& qq, Eigen::Vector2d* e) {
    if (kinematics::ForwardKinematics(ecm, qq, data) != kinematics::KinematicsStatus::kOk) return false;
    const frames::Vec3 p_C = data.X_BT.inverse() * p_E;
    if (!(p_C.z() > 0.0)) return false;
    *e = Eigen::Vector2d(p_C.x() / p_C.z(), p_C.y() / p_C.z());
    return true;
  };
  for (int it = 0; it < 50; ++it) {
    Eigen::Vector2d e;
    if (!error(q, &e)) return false;
    if (e.norm() < 1e-6) {
      *out = q;
      return true;
    }
    Eigen::Matrix2d J;
    for (int j = 0; j < 2; ++j) {  // yaw, pitch
      kinematics::JointVector qh = q;
      qh[j] += 1e-7;
      Eigen::Vector2d eh;
      if (!error(qh, &eh)) return false;
      J.col(j) = (eh - e) / 1e-7;
    }
    const Eigen::Vector2d dq = J.colPivHouseholderQr().solve(-e);
    if (!dq.allFinite()) return false;
    q[0] += dq[0];
    q[1] += dq[1];
    kinematics::ClampToLimits(ecm, q);
  }
  return false;
}

namespace {

// Every visited spot's skin quartet, and the end-effector quartet at its touchdown, images inside the border:
// from the fixed camera, or with a moving endoscope from the ECM aimed at the spot.
void CheckSpotsInView(const System& s, const TrueScene& truth, const frames::Pose& X_WC_fixed,
                      const camera::Intrinsics& k, const LandmarkGeometry& lm, const kinematics::ChainModel& ecm,
                      const kinematics::JointVector& q_ecm, bool ecm_moves) {
  const std::vector<frames::Pose>& X_WS = truth.X_WS;
  const camera::PinholeCamera cam(k);
  const frames::Pose X_WE = MakeX_WE(s);
  const size_t visited = s.task().spots_to_visit() == 0 ? X_WS.size()
                                                         : std::min<size_t>(s.task().spots_to_visit(), X_WS.size());
  for (size_t i = 0; i < visited; ++i) {
    frames::Pose X_CW = X_WC_fixed.inverse();
    if (ecm_moves) {
      kinematics::JointVector q;
      if (!AimEcmAt(ecm, X_WE, q_ecm, X_WS[i].translation(), &q)) {
        Fail(s, "spots", "spot " + std::to_string(i) + ": the endoscope cannot be aimed at it within its joint limits");
      }
      X_CW = (X_WE * Fk(ecm, q)).inverse();
    }
    std::vector<std::pair<frames::Vec3, const char*>> points;
    for (const frames::Vec3& p : truth.spheres_W[i]) points.emplace_back(p, "skin");
    for (double height : {lm.marker_height_m, lm.told_marker_height_m}) {
      for (double lift : {0.0, 0.003}) {
        const frames::Pose X_WT = X_WS[i] * Eigen::Translation3d(0, 0, -lift);
        for (const frames::Vec3& p_T : lm.CornersInTool(height)) points.emplace_back(X_WT * p_T, "end-effector");
      }
    }
    for (const auto& [p_W, what] : points) {
      camera::SphereImage img;
      const bool projected = camera::ProjectSphere(cam, X_CW * p_W, lm.sphere_radius_m, &img) == camera::SphereStatus::kOk;
      double margin = -1.0;
      if (projected) {
        // Half extents of the ellipse (p - c)^T E (p - c) <= 1 along u and v: sqrt of the diagonal of E^-1.
        const Eigen::Matrix2d inv = img.shape_px.inverse();
        const double hu = std::sqrt(std::max(inv(0, 0), 0.0)), hv = std::sqrt(std::max(inv(1, 1), 0.0));
        margin = std::min({img.centre_px.x() - hu + 0.5, k.width_px - 0.5 - (img.centre_px.x() + hu),
                           img.centre_px.y() - hv + 0.5, k.height_px - 0.5 - (img.centre_px.y() + hv)});
      }
      if (!(margin >= kViewMarginPx)) {
        char buffer[400];
        std::snprintf(buffer, sizeof buffer,
                      "spot %zu: a landmark of the %s quartet at touchdown %s (image centre (%.1f, %.1f) px)%s; the "
                      "camera cannot follow the tool there: move the spots (spots) or the camera (ecm.joint_positions)%s",
                      i, what,
                      !projected    ? "does not project into the camera"
                      : margin < 0.0 ? ("reaches " + Short(-margin) + " px beyond the image border").c_str()
                                     : ("comes within " + Short(margin) + " px of the image border, under " +
                                        Short(kViewMarginPx) + " px").c_str(),
                      img.centre_px.x(), img.centre_px.y(), ecm_moves ? " with the endoscope aimed at the spot" : "",
                      ecm_moves ? "" : ", or let hfv-ecm move it (ecm_view.enabled)");
        Fail(s, "spots", buffer);
      }
    }
  }
}

// Home joint values: the configured ones, or an IK solution of home.x_rt from a straight, half-inserted seed.
kinematics::JointVector HomeJoints(const System& s, const kinematics::ChainModel& psm, const IkConfig& ik_config) {
  if (s.home().has_joint_positions()) return ToJointVector(s.home().joint_positions().q());
  kinematics::JointVector seed = kinematics::JointVector::Zero(psm.NumJoints());
  kinematics::ClampToLimits(psm, seed);
  for (int i = 0; i < psm.NumJoints(); ++i) {
    if (psm.Joint(i).type == kinematics::JointType::kPrismatic) {
      seed[i] = 0.5 * (s.psm().working_insertion_min_m() + psm.Joint(i).upper);
    }
  }
  ik::IkOptions options = ik_config.options;
  options.displacement_cap_tick_s = 0.0;  // a configure-time solve, not a tick
  options.gain = 1.0;
  options.max_iterations = std::max(options.max_iterations, 200);
  ik::IkWorkspace ws(psm);
  kinematics::JointVector q(psm.NumJoints());
  const ik::IkStatus st = ik::Solve(psm, options, config::ToIsometry(s.home().x_rt()), seed, ws, q);
  if (!st.converged) {
    Fail(s, "home.x_rt",
         std::string("out of reach of the PSM (IK ") + ik::ToString(st.reason) + ", residual " +
             Short(st.residual_position_m) + " m, " + Short(st.residual_rotation_rad) + " rad)");
  }
  return q;
}

}  // namespace

Scene::Scene(const System& s)
    : name(s.name()),
      psm(BuildChain(s, MakePsmParameters(s), "psm", "psm.x_6t")),
      ecm(BuildChain(s, MakeEcmParameters(s), "ecm", "ecm.x_kc")),
      q_ecm(MakeEcmJointPositions(s)),
      X_WR(MakeX_WR(s)),
      X_WE(MakeX_WE(s)),
      X_WC(CameraPose(s, ecm)),
      X_RC(X_WR.inverse() * X_WC),
      X_RC_told(X_RC * config::ToIsometry(s.ecm().told_camera_error())),
      X_EC0(Fk(ecm, q_ecm)),
      intrinsics(MakeIntrinsics(s)),
      tick_s(MakeTick_s(s)),
      hybrid(MakeHybridParams(s)),
      home(MakeHomeParams(s)),
      ik(MakeIkConfig(s)),
      q_home(HomeJoints(s, psm, ik)),
      X_RT_home(Fk(psm, q_home)),
      X_WS(MakeSpotFrames(s)),
      landmarks(MakeLandmarkGeometry(s)),
      truth(MakeTrueScene(s, landmarks)) {
  ecm_moves = s.has_ecm_view() && s.ecm_view().enabled();
  if (ecm_moves && s.features().source() == config::ORACLE) {
    Fail(s, "ecm_view.enabled", "a moving endoscope needs features.source IMAGE (the oracle's spot frames are fixed in the camera)");
  }
  if (s.has_ecm_view()) ecm_view = MakeEcmViewLawParams(s, ecm, intrinsics, tick_s);
  if (!kinematics::WithinLimits(psm, q_home)) {
    Fail(s, s.home().has_joint_positions() ? "home.joint_positions.q" : "home.x_rt", "outside the PSM's joint limits");
  }
  CheckSpotsInView(s, truth, X_WC, intrinsics, landmarks, ecm, q_ecm, ecm_moves);
}

frames::Pose Scene::ToldCameraInR(const frames::Pose& X_EC) const {
  if (X_EC.matrix() == X_EC0.matrix()) return X_RC_told;
  return X_RC_told * (X_EC0.inverse() * X_EC);
}

frames::Pose Scene::X_RT_touchdown(size_t i) const { return X_WR.inverse() * X_WS.at(i); }

Scene LoadScene(const std::string& path) {
  const System s = config::LoadSystemConfig(path);
  try {
    return Scene(s);
  } catch (const config::ConfigError& e) {
    throw config::ConfigError(path, e.Issues());
  }
}

}  // namespace hfv::model
