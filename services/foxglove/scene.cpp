#include "foxglove/scene.hpp"

#include <hfv/msg/hfv.h>

#include <cmath>

#include "foxglove/foxglove_json.hpp"

namespace hfv::foxglove {

namespace {

using frames::Pose;
using frames::Vec3;
using nlohmann::json;

json V(const Vec3& v) { return {{"x", v.x()}, {"y", v.y()}, {"z", v.z()}}; }
json Q(const Eigen::Quaterniond& q) { return {{"x", q.x()}, {"y", q.y()}, {"z", q.z()}, {"w", q.w()}}; }
json P(const Vec3& p, const Eigen::Quaterniond& q) { return {{"position", V(p)}, {"orientation", Q(q)}}; }
json C(const std::array<double, 3>& rgb, double a = 1.0) {
  return {{"r", rgb[0]}, {"g", rgb[1]}, {"b", rgb[2]}, {"a", a}};
}
std::array<double, 3> Rgb(const config::Rgb& c) { return {c.r() / 255.0, c.g() / 255.0, c.b() / 255.0}; }

json Entity(const std::string& id, int64_t stamp_ns) {
  json e;
  e["timestamp"] = Time(stamp_ns);
  e["frame_id"] = "W";
  e["id"] = id;
  e["lifetime"] = {{"sec", 0}, {"nsec", 0}};
  e["frame_locked"] = false;
  e["metadata"] = json::array();
  for (const char* k : {"arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"}) {
    e[k] = json::array();
  }
  return e;
}

/// Rotation taking `from` (unit) onto the direction of `to`.
Eigen::Quaterniond Along(const Vec3& from, const Vec3& to) {
  return Eigen::Quaterniond::FromTwoVectors(from, to.normalized());
}

json Cylinder(const Vec3& a, const Vec3& b, double diameter, const std::array<double, 3>& rgb) {
  const Vec3 d = b - a;
  const double length = d.norm();
  json c;
  c["pose"] = P(0.5 * (a + b), length > 1e-9 ? Along(Vec3::UnitZ(), d) : Eigen::Quaterniond::Identity());
  c["size"] = V(Vec3(diameter, diameter, length));
  c["bottom_scale"] = 1.0;
  c["top_scale"] = 1.0;
  c["color"] = C(rgb);
  return c;
}

json Sphere(const Vec3& centre, double diameter, const std::array<double, 3>& rgb) {
  return {{"pose", P(centre, Eigen::Quaterniond::Identity())}, {"size", V(Vec3::Constant(diameter))}, {"color", C(rgb)}};
}

json Transform(int64_t stamp_ns, const std::string& parent, const std::string& child, const Pose& X) {
  return {{"timestamp", Time(stamp_ns)},
          {"parent_frame_id", parent},
          {"child_frame_id", child},
          {"translation", V(X.translation())},
          {"rotation", Q(Eigen::Quaterniond(X.linear()))}};
}

}  // namespace

SceneBuilder::SceneBuilder(const config::System& system) : scene_(system) {
  skin_centre_x_ = system.skin().centre().x_m();
  skin_centre_y_ = system.skin().centre().y_m();
  skin_size_x_ = system.skin().size_x_m();
  skin_size_y_ = system.skin().size_y_m();
  shaft_radius_ = 0.5 * system.psm().shaft_diameter_m();
  const auto& colours = system.landmarks().colours();
  colour_ee_ = Rgb(colours.end_effector());
  colour_idle_ = Rgb(colours.idle());
  colour_target_ = Rgb(colours.target());
  colour_done_ = Rgb(colours.done());
}

json SceneBuilder::StaticUpdate(int64_t stamp_ns) const {
  json skin = Entity("skin", stamp_ns);
  {
    // A 40 x 40 grid over the footprint, each vertex on the true surface.
    constexpr int kN = 40;
    json points = json::array(), indices = json::array();
    for (int i = 0; i <= kN; ++i) {
      for (int j = 0; j <= kN; ++j) {
        const double x = skin_centre_x_ + skin_size_x_ * (static_cast<double>(i) / kN - 0.5);
        const double y = skin_centre_y_ + skin_size_y_ * (static_cast<double>(j) / kN - 0.5);
        const surface::SurfacePoint sp = scene_.truth.surface.Above(x, y);
        points.push_back(V(sp.ok ? sp.point_W : Vec3(x, y, 0.0)));
      }
    }
    for (int i = 0; i < kN; ++i) {
      for (int j = 0; j < kN; ++j) {
        const int a = i * (kN + 1) + j, b = a + 1, c = a + kN + 1, d = c + 1;
        for (int k : {a, c, b, b, c, d}) indices.push_back(k);
      }
    }
    skin["triangles"].push_back({{"pose", P(Vec3::Zero(), Eigen::Quaterniond::Identity())},
                                 {"points", points},
                                 {"color", C({205 / 255.0, 150 / 255.0, 135 / 255.0}, 0.85)},
                                 {"colors", json::array()},
                                 {"indices", indices}});
  }
  json spots = Entity("spot_frames", stamp_ns);
  {
    json points = json::array(), colors = json::array();
    const std::array<std::array<double, 3>, 3> axis_colours = {{{1, 0, 0}, {0, 0.8, 0}, {0, 0.3, 1}}};
    for (const Pose& X_WS : scene_.X_WS) {
      for (int k = 0; k < 3; ++k) {
        points.push_back(V(X_WS.translation()));
        points.push_back(V(X_WS.translation() + 0.006 * X_WS.linear().col(k)));
        colors.push_back(C(axis_colours[static_cast<size_t>(k)]));
        colors.push_back(C(axis_colours[static_cast<size_t>(k)]));
      }
    }
    spots["lines"].push_back({{"type", 2},  // LINE_LIST
                              {"pose", P(Vec3::Zero(), Eigen::Quaterniond::Identity())},
                              {"thickness", 0.0004},
                              {"scale_invariant", false},
                              {"points", points},
                              {"color", C({1, 1, 1})},
                              {"colors", colors},
                              {"indices", json::array()}});
    for (size_t i = 0; i < scene_.X_WS.size(); ++i) {
      spots["texts"].push_back({{"pose", P(scene_.X_WS[i].translation() + Vec3(0, 0, 0.004),
                                           Eigen::Quaterniond::Identity())},
                                {"billboard", true},
                                {"font_size", 12.0},
                                {"scale_invariant", true},
                                {"color", C({1, 1, 1})},
                                {"text", "S" + std::to_string(i + 1)}});
    }
  }
  return {{"deletions", json::array()}, {"entities", json::array({skin, spots})}};
}

bool SceneBuilder::ArmPoints(const std::vector<double>& q, Pose* X_WT, std::vector<Vec3>* points_W) const {
  const int n = scene_.psm.NumJoints();
  if (static_cast<int>(q.size()) < n) return false;
  Eigen::VectorXd qv(n);
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(q[static_cast<size_t>(i)])) return false;
    qv[i] = q[static_cast<size_t>(i)];
  }
  kinematics::ChainData data(scene_.psm);
  if (kinematics::ForwardKinematics(scene_.psm, qv, data) != kinematics::KinematicsStatus::kOk) return false;
  *X_WT = scene_.X_WR * data.X_BT;
  points_W->clear();
  points_W->push_back(scene_.X_WR.translation());
  for (int i = 0; i < n; ++i) points_W->push_back(scene_.X_WR * data.X_BL[static_cast<size_t>(i)].translation());
  points_W->push_back(X_WT->translation());
  return true;
}

json SceneBuilder::LiveUpdate(int64_t stamp_ns, const SceneInputs& in) const {
  json entities = json::array();
  Pose X_WT;
  std::vector<Vec3> points;
  const bool arm_ok = ArmPoints(in.q, &X_WT, &points);
  if (arm_ok) {
    json arm = Entity("arm", stamp_ns);
    const std::array<double, 3> grey = {0.6, 0.6, 0.62};
    // The instrument as the sim renders it: RCM -> wrist pitch axis (link 5) -> wrist yaw axis (link 6) -> tip.
    const Vec3& rcm = points[0];
    const Vec3& wrist = points[5];
    const Vec3& yaw = points[6];
    const Vec3& tip = points.back();
    // The shaft goes on 0.1 m beyond the RCM, away from the wrist (the part outside the body).
    const Vec3 out = (rcm - wrist).normalized();
    arm["cylinders"].push_back(Cylinder(rcm + 0.1 * out, wrist, 2 * shaft_radius_, grey));
    arm["cylinders"].push_back(Cylinder(wrist, yaw, 2 * shaft_radius_, grey));
    arm["cylinders"].push_back(Cylinder(yaw, tip, 2 * shaft_radius_ / 3.0, grey));
    json pts = json::array();
    for (const Vec3& p : points) pts.push_back(V(p));
    arm["lines"].push_back({{"type", 0},  // LINE_STRIP
                            {"pose", P(Vec3::Zero(), Eigen::Quaterniond::Identity())},
                            {"thickness", 2.0},
                            {"scale_invariant", true},
                            {"points", pts},
                            {"color", C({1.0, 0.6, 0.1})},
                            {"colors", json::array()},
                            {"indices", json::array()}});
    entities.push_back(arm);
  }
  json landmarks = Entity("landmarks", stamp_ns);
  const double d = 2 * scene_.landmarks.sphere_radius_m;
  for (size_t i = 0; i < scene_.truth.spheres_W.size(); ++i) {
    const uint32_t status = i < in.spot_status.size() ? in.spot_status[i] : hfv::msg::SPOT_PENDING;
    const auto& rgb = status == hfv::msg::SPOT_TARGET ? colour_target_
                      : status == hfv::msg::SPOT_DONE ? colour_done_
                                                      : colour_idle_;
    for (const Vec3& c : scene_.truth.spheres_W[i]) landmarks["spheres"].push_back(Sphere(c, d, rgb));
  }
  if (arm_ok) {
    for (const Vec3& c_T : scene_.landmarks.CornersInTool(scene_.landmarks.marker_height_m)) {
      landmarks["spheres"].push_back(Sphere(X_WT * c_T, d, colour_ee_));
    }
  }
  entities.push_back(landmarks);
  json force = Entity("force", stamp_ns);
  if (arm_ok && in.have_force && in.force_S.allFinite()) {
    const Vec3 f_W = X_WT.linear() * in.force_S;
    const double magnitude = f_W.norm();
    if (magnitude >= 0.02) {
      const double length = 0.02 * magnitude;  // 20 mm per N
      force["arrows"].push_back({{"pose", P(X_WT.translation(), Along(Vec3::UnitX(), f_W))},
                                 {"shaft_length", 0.7 * length},
                                 {"shaft_diameter", 0.0008},
                                 {"head_length", 0.3 * length},
                                 {"head_diameter", 0.002},
                                 {"color", C({1.0, 0.1, 0.9})}});
    }
  }
  entities.push_back(force);  // an empty entity replaces the last arrow
  entities.push_back(Endoscope(stamp_ns, in));
  return {{"deletions", json::array()}, {"entities", entities}};
}

Pose SceneBuilder::CameraInBase(const SceneInputs& in) const {
  return in.have_camera && in.X_EC.matrix().allFinite() ? in.X_EC : scene_.X_EC0;
}

Pose SceneBuilder::CameraInWorld(const SceneInputs& in) const { return scene_.X_WE * CameraInBase(in); }

json SceneBuilder::Endoscope(int64_t stamp_ns, const SceneInputs& in) const {
  json e = Entity("endoscope", stamp_ns);
  const Pose X_WC = CameraInWorld(in);
  const Vec3 base = scene_.X_WE.translation(), camera = X_WC.translation();
  // The shaft runs through the ECM's RCM (E's origin) to the camera; 0.1 m of it outside, as the arm's.
  const Vec3 axis = camera - base;
  const Vec3 out = axis.norm() > 1e-9 ? Vec3(-axis.normalized()) : Vec3(-X_WC.linear().col(2));
  e["cylinders"].push_back(Cylinder(base + 0.1 * out, camera, kEndoscopeDiameter_m, {0.25, 0.25, 0.3}));
  // The frustum: rays from C through the image corners, and the rectangle they reach at kFrustumDepth_m.
  const camera::Intrinsics& k = scene_.intrinsics;
  const double d = kFrustumDepth_m;
  std::array<Vec3, 4> corners;
  const double us[4] = {0.0, static_cast<double>(k.width_px), static_cast<double>(k.width_px), 0.0};
  const double vs[4] = {0.0, 0.0, static_cast<double>(k.height_px), static_cast<double>(k.height_px)};
  for (size_t i = 0; i < 4; ++i) {
    corners[i] = X_WC * Vec3((us[i] - k.cx_px) / k.fx_px * d, (vs[i] - k.cy_px) / k.fy_px * d, d);
  }
  json points = json::array();
  for (size_t i = 0; i < 4; ++i) {
    points.push_back(V(camera));
    points.push_back(V(corners[i]));
    points.push_back(V(corners[i]));
    points.push_back(V(corners[(i + 1) % 4]));
  }
  e["lines"].push_back({{"type", 2},  // LINE_LIST
                        {"pose", P(Vec3::Zero(), Eigen::Quaterniond::Identity())},
                        {"thickness", 1.5},
                        {"scale_invariant", true},
                        {"points", points},
                        {"color", C({0.3, 0.8, 1.0})},
                        {"colors", json::array()},
                        {"indices", json::array()}});
  return e;
}

json SceneBuilder::Transforms(int64_t stamp_ns, const SceneInputs& in) const {
  json list = json::array();
  list.push_back(Transform(stamp_ns, "W", "R", scene_.X_WR));
  list.push_back(Transform(stamp_ns, "W", "E", scene_.X_WE));
  list.push_back(Transform(stamp_ns, "E", "C", CameraInBase(in)));
  for (size_t i = 0; i < scene_.X_WS.size(); ++i) {
    list.push_back(Transform(stamp_ns, "W", "S" + std::to_string(i + 1), scene_.X_WS[i]));
  }
  Pose X_WT;
  std::vector<Vec3> points;
  if (ArmPoints(in.q, &X_WT, &points)) list.push_back(Transform(stamp_ns, "R", "T", scene_.X_WR.inverse() * X_WT));
  return {{"transforms", list}};
}

}  // namespace hfv::foxglove
