#include "control/spot_frame.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace hfv::control {

bool PlateOnSpot(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const SpotPattern& pattern,
                 camera::Features* s_d_px, camera::Depths* Z_d_m) {
  for (int i = 0; i < 4; ++i) {
    const frames::Vec3 q = X_CS * frames::Vec3(pattern.corners_m[static_cast<size_t>(i)].x(),
                                               pattern.corners_m[static_cast<size_t>(i)].y(),
                                               -pattern.told_marker_height_m);
    camera::SphereImage img;
    if (camera::ProjectSphere(camera, q, pattern.sphere_radius_m, &img) != camera::SphereStatus::kOk) return false;
    s_d_px->segment<2>(2 * i) = img.centre_centred_px;
    (*Z_d_m)(i) = q.z();
  }
  return true;
}

frames::Pose SpotFrameOf(const frames::Vec3& position_A, const frames::Vec3& normal_A, const frames::Vec3& x_axis_A) {
  const frames::Vec3 z = -normal_A.normalized();
  const frames::Vec3 x = (x_axis_A - x_axis_A.dot(z) * z).normalized();
  frames::Pose X_AS = frames::Pose::Identity();
  X_AS.linear() << x, z.cross(x), z;
  X_AS.translation() = position_A;
  return X_AS;
}

frames::Pose TiltOnto(const frames::Pose& X_AS, const frames::Vec3& z_new_A) {
  const frames::Vec3 z = X_AS.linear().col(2);
  const frames::Vec3 n = z_new_A.normalized();
  const frames::Vec3 axis = z.cross(n);
  const double s = axis.norm(), c = z.dot(n);
  frames::Pose out = X_AS;
  if (!(s > 1e-15)) return out;  // already along it (or exactly opposite: no unique smallest turn)
  out.linear() = frames::ExpSO3(axis / s * std::atan2(s, c)) * X_AS.linear();
  return out;
}

frames::Vec3 SpotOnTouchPlane(const frames::Vec3& camera_A, const frames::Vec3& spot_A, const frames::Vec3& n_A,
                              const frames::Vec3& touch_A, double max_move_m) {
  const frames::Vec3 d = spot_A - camera_A;
  const double range = d.norm();
  if (!(range > 0.0) || !(n_A.norm() > 0.0) || !touch_A.allFinite()) return spot_A;
  const frames::Vec3 ray = d / range, n = n_A.normalized();
  const double c = n.dot(ray);
  if (!(std::abs(c) > 0.17)) return spot_A;  // within ~10 degrees of grazing
  const frames::Vec3 on = camera_A + (n.dot(touch_A - camera_A) / c) * ray;
  return (on - spot_A).norm() <= max_move_m ? on : spot_A;
}

namespace {

// The four sphere centres' images of a spot frame (pattern corners, lift_m out of the skin, i.e. along -z).
bool CentreImages(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const SpotPattern& pattern,
                  double lift_m, Eigen::Matrix<double, 8, 1>* uv) {
  for (int i = 0; i < 4; ++i) {
    const auto& c = pattern.corners_m[static_cast<size_t>(i)];
    Eigen::Vector2d p;
    if (camera.Project(X_CS * frames::Vec3(c.x(), c.y(), -lift_m), &p) != camera::ProjectStatus::kOk) return false;
    uv->segment<2>(2 * i) = p;
  }
  return true;
}

}  // namespace

bool RefitToNormal(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const frames::Vec3& z_new_C,
                   const SpotPattern& pattern, double lift_m, frames::Pose* out) {
  Eigen::Matrix<double, 8, 1> own;
  if (!CentreImages(camera, X_CS, pattern, lift_m, &own)) return false;
  std::array<Eigen::Vector2d, 4> centres;
  for (int i = 0; i < 4; ++i) centres[static_cast<size_t>(i)] = own.segment<2>(2 * i);
  return RefitToNormal(camera, X_CS, z_new_C, pattern, lift_m, centres, out);
}

bool RefitToNormal(const camera::PinholeCamera& camera, const frames::Pose& X_CS, const frames::Vec3& z_new_C,
                   const SpotPattern& pattern, double lift_m, const std::array<Eigen::Vector2d, 4>& centres_px,
                   frames::Pose* out) {
  using Vec8 = Eigen::Matrix<double, 8, 1>;
  Vec8 target;
  for (int i = 0; i < 4; ++i) target.segment<2>(2 * i) = centres_px[static_cast<size_t>(i)];
  if (!z_new_C.allFinite() || !(z_new_C.norm() > 0.0) || !target.allFinite()) return false;
  const frames::Vec3 z = z_new_C.normalized();
  frames::Pose X = TiltOnto(X_CS, z);
  // Parameters: the translation (3) and the roll about z (1), as increments of X.
  auto apply = [&](const frames::Pose& base, const Eigen::Vector4d& d) {
    frames::Pose next = base;
    next.linear() = frames::ExpSO3(z * d(3)) * base.linear();
    next.translation() = base.translation() + d.head<3>();
    return next;
  };
  for (int iter = 0; iter < 10; ++iter) {
    Vec8 uv;
    if (!CentreImages(camera, X, pattern, lift_m, &uv)) return false;
    const Vec8 r = target - uv;
    Eigen::Matrix<double, 8, 4> J;
    constexpr double kStep = 1e-6;  // of each parameter [m, rad], for the forward differences
    for (int k = 0; k < 4; ++k) {
      Vec8 uv_k;
      if (!CentreImages(camera, apply(X, kStep * Eigen::Vector4d::Unit(k)), pattern, lift_m, &uv_k)) return false;
      J.col(k) = (uv_k - uv) / kStep;
    }
    const Eigen::Vector4d step = (J.transpose() * J).ldlt().solve(J.transpose() * r);
    if (!step.allFinite()) return false;
    X = apply(X, step);
    if (step.head<3>().norm() < 1e-9 && std::abs(step(3)) < 1e-9) {
      *out = X;
      return true;
    }
  }
  return false;
}

frames::Vec3 TurnToward(const frames::Vec3& from, const frames::Vec3& to, double max_rad) {
  const frames::Vec3 a = from.normalized(), b = to.normalized();
  const frames::Vec3 axis = a.cross(b);
  const double s = axis.norm(), angle = std::atan2(s, a.dot(b));
  if (angle <= max_rad || !(s > 1e-15)) return angle <= max_rad ? b : a;
  return frames::ExpSO3(axis / s * max_rad) * a;
}

void ValidateNormalRefinerParams(const NormalRefinerParams& p) {
  auto reject = [](const char* field, double v, const char* expected) {
    std::ostringstream os;
    os << "NormalRefinerParams." << field << " = " << v << ", expected " << expected;
    throw std::invalid_argument(os.str());
  };
  if (!(p.gain_per_tick > 0.0 && p.gain_per_tick <= 1.0)) reject("gain_per_tick", p.gain_per_tick, "in (0, 1]");
  if (!(p.min_force_n > 0.0 && std::isfinite(p.min_force_n))) reject("min_force_n", p.min_force_n, "> 0 N");
  if (!(p.max_tilt_rad > 0.0 && p.max_tilt_rad < 1.5)) reject("max_tilt_rad", p.max_tilt_rad, "in (0, 1.5) rad");
  if (!(p.max_slide_m > 0.0 && std::isfinite(p.max_slide_m))) reject("max_slide_m", p.max_slide_m, "> 0 m");
}

NormalRefiner::NormalRefiner(const NormalRefinerParams& p) : p_(p) { ValidateNormalRefinerParams(p_); }

void NormalRefiner::Reset() {
  have_ = false;
  samples_ = 0;
}

const frames::Vec3& NormalRefiner::Update(const frames::Vec3& n_camera_R, const frames::Vec3& f_on_skin_R,
                                          bool contact, const frames::Vec3& tip_step_R) {
  const bool camera_ok = n_camera_R.allFinite() && n_camera_R.norm() > 0.5;
  if (samples_ == 0 && camera_ok) {  // not refined yet: follow the camera's (averaging) estimate
    n_ = n_camera_R.normalized();
    have_ = true;
  }
  if (!have_ || !contact || !f_on_skin_R.allFinite() || !tip_step_R.allFinite()) return n_;
  const frames::Vec3 across = tip_step_R - tip_step_R.dot(n_) * n_;
  if (across.norm() > p_.max_slide_m) return n_;  // sliding: friction tilts the force
  const double f = f_on_skin_R.norm();
  if (!(f >= p_.min_force_n)) return n_;
  const frames::Vec3 d = f_on_skin_R / f;
  const frames::Vec3 reference = camera_ok ? n_camera_R.normalized() : n_;
  if (std::acos(std::clamp(d.dot(reference), -1.0, 1.0)) > p_.max_tilt_rad) return n_;
  ++samples_;
  const double gain = std::max(1.0 / samples_, p_.gain_per_tick);
  sum_ = samples_ == 1 ? d : frames::Vec3(sum_ + gain * (d - sum_));
  n_ = sum_.normalized();
  return n_;
}

}  // namespace hfv::control
