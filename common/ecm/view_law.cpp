#include "ecm/view_law.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfv::ecm {
namespace {

using kinematics::ChainModel;
using kinematics::JointType;

// A joint closer than this to a limit counts as on it [rad or m].
constexpr double kOnLimit = 1e-9;

const char* const kJointNames[kEcmJoints] = {"yaw", "pitch", "insertion", "roll"};

[[noreturn]] void Fail(const std::string& field, double value, const std::string& expected) {
  std::ostringstream os;
  os << "EcmViewLawParams." << field << " is " << value << ", expected " << expected;
  throw std::invalid_argument(os.str());
}

void RequirePositive(const std::string& field, double value) {
  if (!std::isfinite(value) || value <= 0.0) Fail(field, value, "a finite number > 0");
}

void RequireFraction(const std::string& field, double value) {
  if (!std::isfinite(value) || value < 0.0 || value > 1.0) Fail(field, value, "a fraction in [0, 1]");
}

// Per image axis: how far the box [lo, hi] sticks out of [a, b] (box minus rectangle, 0 inside); a box at least
// as wide as the rectangle is centred on it instead (continuous where the widths are equal).
double AxisError(double lo, double hi, double a, double b) {
  if (hi - lo >= b - a) return 0.5 * (lo + hi) - 0.5 * (a + b);
  if (lo < a) return lo - a;
  if (hi > b) return hi - b;
  return 0.0;
}

double SqrtPos(double x) { return x > 0.0 ? std::sqrt(x) : 0.0; }

// The fastest rate v from which the steps v, v - a_dt, v - 2 a_dt, ... (each held for dt, then 0) cover at most
// dist >= 0: with v = a_dt (m + f), m an integer >= 0 and f in (0, 1], they cover a_dt dt (m + 1) (m / 2 + f).
// Following it the rate falls by exactly a_dt per tick and the last step lands on the limit: the discrete form of
// sqrt(2 a d), which would exceed the acceleration limit on the final ticks.
double BrakingRate(double dist, double a_dt, double dt) {
  if (dist <= 0.0) return 0.0;
  const double D = dist / (a_dt * dt);
  const double n = 0.5 * (SqrtPos(1.0 + 8.0 * D) - 1.0);  // n (n + 1) / 2 = D
  const double m = std::max(0.0, std::ceil(n) - 1.0);
  const double f = std::min(1.0, D / (m + 1.0) - 0.5 * m);
  return a_dt * (m + f);
}

}  // namespace

const char* ToString(EcmViewMode mode) {
  switch (mode) {
    case EcmViewMode::kHold:
      return "hold";
    case EcmViewMode::kTrack:
      return "track";
    case EcmViewMode::kFrozenInContact:
      return "frozen in contact";
    case EcmViewMode::kRecentre:
      return "recentre";
    case EcmViewMode::kBlocked:
      return "blocked at a joint limit";
    case EcmViewMode::kInvalidInput:
      return "invalid input";
  }
  return "unknown";
}

void ValidateEcmViewLawParams(const EcmViewLawParams& p, const ChainModel& model, const camera::Intrinsics& k) {
  camera::ValidateIntrinsics(k);
  if (model.NumJoints() != kEcmJoints) {
    throw std::invalid_argument("EcmViewLaw: chain '" + model.Name() + "' has " +
                                std::to_string(model.NumJoints()) +
                                " joints, expected 4 (ECM yaw, pitch, insertion, roll)");
  }
  for (int i = 0; i < kEcmJoints; ++i) {
    const JointType want = i == kInsertion ? JointType::kPrismatic : JointType::kRevolute;
    if (model.Joint(i).type != want) {
      throw std::invalid_argument("EcmViewLaw: joint " + std::to_string(i) + " ('" + model.Joint(i).name +
                                  "') of chain '" + model.Name() + "' is " +
                                  (want == JointType::kPrismatic ? "revolute, expected prismatic (insertion)"
                                                                 : "prismatic, expected revolute"));
    }
  }
  const double W = k.width_px;
  const double H = k.height_px;
  RequireFraction("region_u_min", p.region_u_min);
  RequireFraction("region_u_max", p.region_u_max);
  RequireFraction("region_v_min", p.region_v_min);
  RequireFraction("region_v_max", p.region_v_max);
  if (p.region_u_max <= p.region_u_min) Fail("region_u_max", p.region_u_max, "> region_u_min");
  if (p.region_v_max <= p.region_v_min) Fail("region_v_max", p.region_v_max, "> region_v_min");
  RequirePositive("working_distance_m", p.working_distance_m);
  if (!std::isfinite(p.deadband_px) || p.deadband_px < 0.0) Fail("deadband_px", p.deadband_px, "a finite number >= 0");
  const double region_w = (p.region_u_max - p.region_u_min) * W;
  const double region_h = (p.region_v_max - p.region_v_min) * H;
  if (2.0 * p.deadband_px >= std::min(region_w, region_h)) {
    Fail("deadband_px", p.deadband_px,
         "< half the region's smaller side (" + std::to_string(0.5 * std::min(region_w, region_h)) + " px)");
  }
  RequirePositive("depth_deadband_m", p.depth_deadband_m);
  RequirePositive("border_margin_px", p.border_margin_px);
  RequirePositive("recentre_clearance_px", p.recentre_clearance_px);
  const double m = p.border_margin_px;
  if (2.0 * (m + p.recentre_clearance_px) >= std::min(W, H)) {
    Fail("border_margin_px", m,
         "such that 2 (border_margin_px + recentre_clearance_px) < the image's smaller side (" +
             std::to_string(std::min(W, H)) + " px)");
  }
  // The region must keep clear of the border margin, or tracking would park points where a recentre starts.
  if (p.region_u_min * W < m) Fail("region_u_min", p.region_u_min, ">= border_margin_px / width");
  if ((1.0 - p.region_u_max) * W < m) Fail("region_u_max", p.region_u_max, "<= 1 - border_margin_px / width");
  if (p.region_v_min * H < m) Fail("region_v_min", p.region_v_min, ">= border_margin_px / height");
  if ((1.0 - p.region_v_max) * H < m) Fail("region_v_max", p.region_v_max, "<= 1 - border_margin_px / height");
  RequirePositive("max_dt_s", p.max_dt_s);
  RequirePositive("image_gain_per_s", p.image_gain_per_s);
  RequirePositive("depth_gain_per_s", p.depth_gain_per_s);
  if (p.image_gain_per_s * p.max_dt_s >= 1.0) Fail("image_gain_per_s", p.image_gain_per_s, "< 1 / max_dt_s");
  if (p.depth_gain_per_s * p.max_dt_s >= 1.0) Fail("depth_gain_per_s", p.depth_gain_per_s, "< 1 / max_dt_s");
  for (int i = 0; i < kEcmJoints; ++i) {
    const std::string joint = std::string("[") + std::to_string(i) + "] (" + kJointNames[i] + ")";
    const double chain_cap = model.VelocityLimits()[i];
    const double v = p.velocity_max[i];
    if (!std::isfinite(v) || v <= 0.0 || v >= chain_cap) {
      Fail("velocity_max" + joint, v, "> 0 and strictly below the chain's cap " + std::to_string(chain_cap));
    }
    RequirePositive("acceleration_max" + joint, p.acceleration_max[i]);
  }
  if (!std::isfinite(p.blocked_fraction) || p.blocked_fraction < 0.0 || p.blocked_fraction >= 1.0) {
    Fail("blocked_fraction", p.blocked_fraction, "in [0, 1)");
  }
  RequirePositive("singular_value_threshold", p.singular_value_threshold);
  RequirePositive("damping_max", p.damping_max);
}

EcmViewLaw::EcmViewLaw(const ChainModel& model, const camera::Intrinsics& intrinsics, const EcmViewLawParams& params)
    : model_((ValidateEcmViewLawParams(params, model, intrinsics), model)),
      camera_(intrinsics),
      params_(params),
      chain_(model_) {
  const double W = intrinsics.width_px;
  const double H = intrinsics.height_px;
  // Image extent: [-0.5, W - 0.5] x [-0.5, H - 0.5] (pixel centres at integers).
  region_ = {-0.5 + params.region_u_min * W, -0.5 + params.region_u_max * W, -0.5 + params.region_v_min * H,
             -0.5 + params.region_v_max * H};
  const double d = params.deadband_px;
  track_target_ = {region_.u0 + d, region_.u1 - d, region_.v0 + d, region_.v1 - d};
  const double s = params.border_margin_px + params.recentre_clearance_px;
  recentre_target_ = {-0.5 + s, W - 0.5 - s, -0.5 + s, H - 0.5 - s};
}

void EcmViewLaw::Reset() {
  tracking_ = false;
  recentring_ = false;
  qdot_prev_.setZero();
  have_command_ = false;
  last_q_cmd_.setZero();
}

EcmViewOutcome EcmViewLaw::Hold(EcmViewOutcome out, const Vec4& q, EcmViewMode mode) {
  out.mode = mode;
  out.command_valid = true;
  out.q_cmd = q;
  out.qdot_cmd.setZero();
  qdot_prev_.setZero();
  have_command_ = true;
  last_q_cmd_ = q;
  return out;
}

Vec4 EcmViewLaw::SolveRates(const Eigen::Matrix<double, 3, kEcmJoints>& A_full, const Eigen::Vector3d& r,
                            bool use_depth, const bool active[kEcmJoints], bool* damped) const {
  // Roll is never in the task (see the header), so the columns are yaw, pitch and insertion: a 3x3 problem.
  Eigen::Matrix3d A = A_full.leftCols<3>();
  Eigen::Vector3d rhs = r;
  const int rows = use_depth ? 3 : 2;
  if (!use_depth) {
    A.row(2).setZero();
    rhs(2) = 0.0;
  }
  int cols = 0;
  for (int j = 0; j < 3; ++j) {
    if (active[j]) {
      ++cols;
    } else {
      A.col(j).setZero();
    }
  }
  Vec4 qdot = Vec4::Zero();
  const int rank = std::min(rows, cols);
  if (rank == 0) return qdot;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d& sv = svd.singularValues();  // descending
  // Damping from the smallest singular value that the used rows and columns can have (the zeroed ones add exact
  // zeros, which are no singularity).
  const double sigma = sv(rank - 1);
  double lambda2 = 0.0;
  if (sigma < params_.singular_value_threshold) {
    const double ratio = sigma / params_.singular_value_threshold;
    lambda2 = params_.damping_max * params_.damping_max * (1.0 - ratio * ratio);
    *damped = true;
  }
  const double tiny = 1e-12 * std::max(sv(0), 1e-300);
  const Eigen::Vector3d Ut_r = svd.matrixU().transpose() * rhs;
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int i = 0; i < 3; ++i) {
    const double s = sv(i);
    if (s <= tiny) continue;
    x.noalias() += svd.matrixV().col(i) * (s / (s * s + lambda2) * Ut_r(i));
  }
  for (int j = 0; j < 3; ++j) qdot(j) = active[j] ? x(j) : 0.0;
  return qdot;
}

EcmViewLaw::PointBox EcmViewLaw::BoxOf(const EcmViewInputs& in) const {
  const camera::Intrinsics& k = camera_.intrinsics();
  const double W = k.width_px;
  const double H = k.height_px;
  PointBox b;
  b.u0 = std::numeric_limits<double>::infinity();
  b.u1 = -b.u0;
  b.v0 = b.u0;
  b.v1 = -b.u0;
  b.border = std::numeric_limits<double>::infinity();
  for (int i = 0; i < in.num_points; ++i) {
    const ImagePoint& pt = in.points[i];
    if (!pt.valid || !std::isfinite(pt.u_px) || !std::isfinite(pt.v_px)) continue;
    ++b.n_valid;
    b.u0 = std::min(b.u0, pt.u_px);
    b.u1 = std::max(b.u1, pt.u_px);
    b.v0 = std::min(b.v0, pt.v_px);
    b.v1 = std::max(b.v1, pt.v_px);
    const double du = std::min(pt.u_px + 0.5, W - 0.5 - pt.u_px);
    const double dv = std::min(pt.v_px + 0.5, H - 0.5 - pt.v_px);
    b.border = std::min(b.border, std::min(du, dv));
  }
  return b;
}

bool EcmViewLaw::ChooseMode(const EcmViewInputs& in, const PointBox& b, bool depth_ok, EcmViewOutcome* out,
                            bool* use_depth) {
  const EcmViewLawParams& p = params_;
  Eigen::Vector2d e_img;
  *use_depth = false;
  if (in.tool_in_contact) {
    tracking_ = false;
    const Rect& t = recentre_target_;
    e_img << AxisError(b.u0, b.u1, t.u0, t.u1), AxisError(b.v0, b.v1, t.v0, t.v1);
    out->image_error_px = e_img;
    const bool cleared = e_img.cwiseAbs().maxCoeff() <= 0.5 * p.recentre_clearance_px;
    if (!(out->near_border || recentring_) || cleared) {
      recentring_ = false;
      out->mode = EcmViewMode::kFrozenInContact;
      return false;
    }
    recentring_ = true;
    out->mode = EcmViewMode::kRecentre;
    return true;
  }
  recentring_ = false;
  const Rect& t = in.centre_points ? track_target_ : recentre_target_;
  e_img << AxisError(b.u0, b.u1, t.u0, t.u1), AxisError(b.v0, b.v1, t.v0, t.v1);
  out->image_error_px = e_img;
  const double e_max = e_img.cwiseAbs().maxCoeff();
  const double e_z = std::abs(out->depth_error_m);
  if (!tracking_) {
    tracking_ = e_max > 2.0 * p.deadband_px || (depth_ok && e_z > p.depth_deadband_m);
  } else {
    tracking_ = !(e_max <= 0.5 * p.deadband_px && (!depth_ok || e_z <= 0.5 * p.depth_deadband_m));
  }
  if (!tracking_) {
    out->mode = EcmViewMode::kHold;
    return false;
  }
  *use_depth = depth_ok;
  out->mode = EcmViewMode::kTrack;
  return true;
}

void EcmViewLaw::TaskJacobian(const Vec4& q, const PointBox& b, bool depth_ok, double target_depth_m,
                              const EcmViewOutcome& out, Eigen::Matrix<double, 3, kEcmJoints>* A,
                              Eigen::Vector3d* r) {
  const EcmViewLawParams& p = params_;
  const camera::Intrinsics& k = camera_.intrinsics();
  kinematics::ComputeJacobian(model_, q, chain_);  // q is finite and of size 4
  const frames::Mat3 Rt = chain_.X_BT.linear().transpose();
  Eigen::Matrix<double, 6, kEcmJoints> J_C;
  J_C.topRows<3>().noalias() = Rt * chain_.J_T.topRows<3>();
  J_C.bottomRows<3>().noalias() = Rt * chain_.J_T.bottomRows<3>();
  const double Z = depth_ok ? target_depth_m : p.working_distance_m;
  const camera::Vec2 centre(0.5 * (b.u0 + b.u1) - k.cx_px, 0.5 * (b.v0 + b.v1) - k.cy_px);
  camera::Mat26 L;
  camera_.PointInteraction(centre, Z, &L);  // finite centre, Z > kMinDepth_m: kOk
  const double x = centre.x() * Z / k.fx_px;
  const double y = centre.y() * Z / k.fy_px;
  Eigen::Matrix<double, 1, 6> depth_row;
  depth_row << 0.0, 0.0, -1.0, -y, x, 0.0;  // dZ/dt of a static point at (x, y, Z): -v_z - (w x p)_z
  A->row(0).noalias() = L.row(0) * J_C / k.fx_px;
  A->row(1).noalias() = L.row(1) * J_C / k.fy_px;
  A->row(2).noalias() = depth_row * J_C / p.working_distance_m;
  *r = Eigen::Vector3d(-p.image_gain_per_s * out.image_error_px.x() / k.fx_px,
                       -p.image_gain_per_s * out.image_error_px.y() / k.fy_px,
                       -p.depth_gain_per_s * out.depth_error_m / p.working_distance_m);
}

Vec4 EcmViewLaw::RatesWithinLimits(const Vec4& q, const Eigen::Matrix<double, 3, kEcmJoints>& A,
                                   const Eigen::Vector3d& r, bool use_depth, bool active[kEcmJoints],
                                   EcmViewOutcome* out) const {
  const Vec4 lower = model_.LowerLimits().head<kEcmJoints>();
  const Vec4 upper = model_.UpperLimits().head<kEcmJoints>();
  Vec4 qdot_d = Vec4::Zero();
  for (int pass = 0; pass < kEcmJoints; ++pass) {
    qdot_d = SolveRates(A, r, use_depth, active, &out->damped);
    bool changed = false;
    for (int j = 0; j < kEcmJoints; ++j) {
      if (!active[j]) continue;
      const bool out_low = q(j) <= lower(j) + kOnLimit && qdot_d(j) < 0.0;
      const bool out_high = q(j) >= upper(j) - kOnLimit && qdot_d(j) > 0.0;
      if (out_low || out_high) {
        active[j] = false;
        out->limit_active = true;
        changed = true;
      }
    }
    if (!changed) break;
  }
  for (int j = 0; j < kEcmJoints; ++j) {
    if (!active[j]) qdot_d(j) = 0.0;
  }
  return qdot_d;
}

Vec4 EcmViewLaw::ShapeRates(const Vec4& q, Vec4 qdot_d, const bool active[kEcmJoints], double dt,
                            EcmViewOutcome* out) const {
  const EcmViewLawParams& p = params_;
  const Vec4 lower = model_.LowerLimits().head<kEcmJoints>();
  const Vec4 upper = model_.UpperLimits().head<kEcmJoints>();
  // Velocity caps: uniform scaling keeps the direction (the achievable image motion).
  double scale = 1.0;
  for (int j = 0; j < kEcmJoints; ++j) scale = std::max(scale, std::abs(qdot_d(j)) / p.velocity_max(j));
  qdot_d /= scale;
  // Acceleration limit on the change from the last tick's rate, again uniformly.
  Vec4 delta = qdot_d - qdot_prev_;
  scale = 1.0;
  for (int j = 0; j < kEcmJoints; ++j) scale = std::max(scale, std::abs(delta(j)) / (p.acceleration_max(j) * dt));
  delta /= scale;
  Vec4 qdot = qdot_prev_ + delta;
  // Braking before a limit, and frozen joints stop.
  for (int j = 0; j < kEcmJoints; ++j) {
    if (!active[j] && (q(j) <= lower(j) + kOnLimit || q(j) >= upper(j) - kOnLimit)) {
      qdot(j) = 0.0;
      continue;
    }
    const double dist = qdot(j) > 0.0 ? upper(j) - q(j) : q(j) - lower(j);
    const double v_max = BrakingRate(dist, p.acceleration_max(j) * dt, dt);
    if (std::abs(qdot(j)) > v_max) {
      qdot(j) = std::copysign(v_max, qdot(j));
      out->limit_active = true;
    }
  }
  return qdot;
}

EcmViewOutcome EcmViewLaw::Step(const EcmViewInputs& in) {
  EcmViewOutcome out;
  const EcmViewLawParams& p = params_;
  const double dt = in.dt_s;
  if (!in.q.allFinite() || !std::isfinite(dt) || dt <= 0.0 || dt > p.max_dt_s || in.num_points < 0 ||
      (in.num_points > 0 && in.points == nullptr)) {
    tracking_ = false;
    recentring_ = false;
    qdot_prev_.setZero();
    out.mode = EcmViewMode::kInvalidInput;
    out.command_valid = have_command_;
    out.q_cmd = last_q_cmd_;
    return out;
  }
  const Vec4 lower = model_.LowerLimits().head<kEcmJoints>();
  const Vec4 upper = model_.UpperLimits().head<kEcmJoints>();
  const Vec4 q = in.q.cwiseMax(lower).cwiseMin(upper);

  // The valid points: bounding box and distance to the image edge.
  const PointBox box = BoxOf(in);
  out.num_valid_points = box.n_valid;
  if (box.n_valid == 0) {
    tracking_ = false;
    recentring_ = false;
    return Hold(out, q, EcmViewMode::kHold);
  }
  out.min_border_distance_px = box.border;
  out.near_border = box.border < p.border_margin_px;
  const bool depth_ok = in.target_depth_known && std::isfinite(in.target_depth_m) &&
                        in.target_depth_m > camera::kMinDepth_m;
  out.depth_used = depth_ok;
  out.depth_error_m = depth_ok ? in.target_depth_m - p.working_distance_m : 0.0;

  // Mode and the error to act on.
  bool use_depth = false;
  if (!ChooseMode(in, box, depth_ok, &out, &use_depth)) return Hold(out, q, out.mode);

  // Task Jacobian A (rows: u / fx, v / fy, Z / Z_work; columns: joints) at the box centre.
  Eigen::Matrix<double, 3, kEcmJoints> A;
  Eigen::Vector3d r;
  TaskJacobian(q, box, depth_ok, in.target_depth_m, out, &A, &r);

  // Active set: yaw and pitch, insertion with the depth term, never roll; a joint on a limit that the solution
  // pushes past is frozen and the rates re-solved without it.
  bool active[kEcmJoints] = {true, true, use_depth, false};
  const Vec4 qdot_d = RatesWithinLimits(q, A, r, use_depth, active, &out);
  // Blocked: with a joint frozen on its limit, the others achieve too little of the wanted rate (the view needs
  // that joint past its limit): hold rather than creep. Achieved fraction: r . (A qdot) / |r|^2 over the used rows.
  if (out.limit_active) {
    const int rows = use_depth ? 3 : 2;
    const Eigen::Vector3d achieved = A * qdot_d;
    const double r2 = r.head(rows).squaredNorm();
    out.achieved_fraction = r2 > 0.0 ? r.head(rows).dot(achieved.head(rows)) / r2 : 1.0;
    if (out.achieved_fraction < p.blocked_fraction) return Hold(out, q, EcmViewMode::kBlocked);
  }
  const Vec4 qdot = ShapeRates(q, qdot_d, active, dt, &out);
  out.q_cmd = (q + qdot * dt).cwiseMax(lower).cwiseMin(upper);
  for (int j = 0; j < kEcmJoints; ++j) {  // a step that lands on a limit lands on it exactly
    if (out.q_cmd(j) != q(j) && std::abs(out.q_cmd(j) - lower(j)) <= kOnLimit) out.q_cmd(j) = lower(j);
    if (out.q_cmd(j) != q(j) && std::abs(out.q_cmd(j) - upper(j)) <= kOnLimit) out.q_cmd(j) = upper(j);
  }
  out.qdot_cmd = (out.q_cmd - q) / dt;
  out.command_valid = true;
  qdot_prev_ = out.qdot_cmd;
  have_command_ = true;
  last_q_cmd_ = out.q_cmd;
  return out;
}

}  // namespace hfv::ecm
