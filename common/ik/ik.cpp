#include "ik/ik.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace hfv::ik {
namespace {

using frames::Vec6;
using kinematics::ChainModel;
using kinematics::JointType;

// A joint closer than this to a bound counts as on it (bounds are reached by assignment, so this only
// absorbs the last bits of a seed that was given on its limit).
constexpr double kOnBound = 1e-12;

bool FiniteInRange(double v, double lo) { return std::isfinite(v) && v > lo; }

bool UsableWorkspace(const ChainModel& model, const IkWorkspace& ws) {
  return ws.num_joints == model.NumJoints() && ws.chain.num_joints == model.NumJoints();
}

// Bounds of this solve around q_ref: the joint limits intersected with the displacement cap, and which of the
// two each bound comes from.
void SetBounds(const ChainModel& model, const IkOptions& options, const kinematics::JointVector& q_ref,
               IkWorkspace& ws) {
  const int n = model.NumJoints();
  ws.lower = model.LowerLimits();
  ws.upper = model.UpperLimits();
  for (int i = 0; i < n; ++i) {
    ws.lower_is_cap[i] = false;
    ws.upper_is_cap[i] = false;
    if (options.displacement_cap_tick_s > 0.0) {
      const double cap = model.VelocityLimits()[i] * options.displacement_cap_tick_s;
      if (q_ref[i] - cap > ws.lower[i]) {
        ws.lower[i] = q_ref[i] - cap;
        ws.lower_is_cap[i] = true;
      }
      if (q_ref[i] + cap < ws.upper[i]) {
        ws.upper[i] = q_ref[i] + cap;
        ws.upper_is_cap[i] = true;
      }
    }
  }
}

void MarkBound(IkWorkspace& ws, int i, bool is_cap) {
  if (is_cap) {
    ws.hit_cap[i] = true;
  } else {
    ws.hit_limit[i] = true;
  }
}

// Weighted, damped least-squares step over the free joints of ws.free for the linearisation J (6 x N) and
// the error e (base axes); frozen joints get 0. Returns sigma_min of W J_free.
double DampedStep(const IkOptions& options, const kinematics::Jacobian& J, const Vec6& e, IkWorkspace& ws,
                  bool& damped) {
  const int n = ws.num_joints;
  const double L = options.rotation_weight_m;
  int nf = 0;
  for (int i = 0; i < n; ++i) {
    if (ws.free[i]) ws.free_index[nf++] = i;
  }
  ws.dq.setZero(n);
  if (nf == 0) return 0.0;
  Vec6 e_w = e;
  e_w.tail<3>() *= L;
  ws.J_free.resize(6, nf);
  for (int k = 0; k < nf; ++k) {
    ws.J_free.col(k) = J.col(ws.free_index[k]);
    ws.J_free.col(k).tail<3>() *= L;
  }
  // Eigen-decomposition of the smaller Gram matrix: its eigenvalues are the squared singular values.
  const bool tall = nf <= 6;
  const int m = tall ? nf : 6;
  ws.normal.resize(m, m);
  if (tall) {
    ws.normal.noalias() = ws.J_free.transpose() * ws.J_free;
    ws.rhs.head(m).noalias() = ws.J_free.transpose() * e_w;
  } else {
    ws.normal.noalias() = ws.J_free * ws.J_free.transpose();
    ws.rhs.head(m) = e_w;
  }
  ws.eigen.compute(ws.normal, Eigen::ComputeEigenvectors);
  if (ws.eigen.info() != Eigen::Success) return 0.0;  // leaves dq = 0: the caller sees no progress
  const auto& ev = ws.eigen.eigenvalues();
  const auto& V = ws.eigen.eigenvectors();
  const double sigma_min = std::sqrt(std::max(0.0, ev[0]));  // ascending order
  double lambda2 = 0.0;
  if (sigma_min < options.singular_value_threshold) {
    const double ratio = sigma_min / options.singular_value_threshold;
    lambda2 = options.damping_max * options.damping_max * (1.0 - ratio * ratio);
    damped = true;
  }
  ws.tmp.resize(m);
  ws.tmp.noalias() = V.transpose() * ws.rhs.head(m);
  for (int k = 0; k < m; ++k) {
    const double denom = std::max(0.0, ev[k]) + lambda2;
    ws.tmp[k] = denom > 0.0 ? ws.tmp[k] / denom : 0.0;  // exactly singular and undamped: drop the direction
  }
  ws.rhs.head(m).noalias() = V * ws.tmp;
  if (tall) {
    for (int k = 0; k < nf; ++k) ws.dq[ws.free_index[k]] = ws.rhs[k];
  } else {
    ws.tmp.resize(nf);
    ws.tmp.noalias() = ws.J_free.transpose() * ws.rhs.head(6);
    for (int k = 0; k < nf; ++k) ws.dq[ws.free_index[k]] = ws.tmp[k];
  }
  return sigma_min;
}

// Shrinks ws.dq uniformly so that no joint exceeds its per-iteration cap.
void CapStep(const ChainModel& model, const IkOptions& options, IkWorkspace& ws) {
  double scale = 1.0;
  for (int i = 0; i < model.NumJoints(); ++i) {
    const double cap = model.Joint(i).type == JointType::kRevolute ? options.max_step_revolute_rad
                                                                    : options.max_step_prismatic_m;
    const double ratio = std::abs(ws.dq[i]) / cap;
    if (ratio > scale) scale = ratio;
  }
  if (scale > 1.0) ws.dq /= scale;
}

// ws.q += ws.dq, clamped into [ws.lower, ws.upper], recording which bounds acted.
void ApplyStep(IkWorkspace& ws) {
  for (int i = 0; i < ws.num_joints; ++i) {
    double v = ws.q[i] + ws.dq[i];
    if (v < ws.lower[i]) {
      v = ws.lower[i];
      MarkBound(ws, i, ws.lower_is_cap[i]);
    } else if (v > ws.upper[i]) {
      v = ws.upper[i];
      MarkBound(ws, i, ws.upper_is_cap[i]);
    }
    ws.q[i] = v;
  }
}

// Flags of the status from the bounds that acted and where the returned q sits.
void FillBoundFlags(const kinematics::JointVector& q, IkWorkspace& ws, IkStatus& status) {
  for (int i = 0; i < ws.num_joints; ++i) {
    const bool on_lower = q[i] <= ws.lower[i] + kOnBound;
    const bool on_upper = q[i] >= ws.upper[i] - kOnBound;
    if (!on_lower && !on_upper) continue;
    const bool is_cap = on_lower ? ws.lower_is_cap[i] : ws.upper_is_cap[i];
    if (is_cap && ws.hit_cap[i]) status.displacement_capped = true;
    if (!is_cap && ws.hit_limit[i]) status.joint_limit_active = true;
  }
  status.limited = status.joint_limit_active || status.displacement_capped;
}

struct Residual {
  double position_m;
  double rotation_rad;
  double weighted;
};

Residual ResidualOf(const IkOptions& options, const Vec6& e) {
  Residual r;
  r.position_m = e.head<3>().norm();
  r.rotation_rad = e.tail<3>().norm();
  r.weighted = std::hypot(r.position_m, options.rotation_weight_m * r.rotation_rad);
  return r;
}

bool WithinTolerance(const IkOptions& options, const Residual& r) {
  return r.position_m <= options.tolerance_position_m && r.rotation_rad <= options.tolerance_rotation_rad;
}

// Common input checks of Solve and StepOnce. On success ws.q holds q clamped into the joint limits
// (hit_limit marks the clamped joints) and the bounds are set around it.
bool PrepareInputs(const ChainModel& model, const IkOptions& options, const frames::Pose& X_BT_target,
                   const kinematics::JointRef& q, IkWorkspace& ws, kinematics::JointOut q_out) {
  const int n = model.NumJoints();
  if (!UsableWorkspace(model, ws) || q.size() != n || q_out.size() != n || !q.allFinite()) return false;
  ws.q = q;
  ws.hit_limit.fill(false);
  ws.hit_cap.fill(false);
  for (int i = 0; i < n; ++i) {
    if (ws.q[i] < model.LowerLimits()[i]) {
      ws.q[i] = model.LowerLimits()[i];
      ws.hit_limit[i] = true;
    } else if (ws.q[i] > model.UpperLimits()[i]) {
      ws.q[i] = model.UpperLimits()[i];
      ws.hit_limit[i] = true;
    }
  }
  q_out = ws.q;  // the safe output should anything below be rejected
  if (options.FirstInvalidField() != nullptr || !frames::IsValidPose(X_BT_target, 1e-6)) return false;
  SetBounds(model, options, ws.q, ws);
  return true;
}

}  // namespace

const char* ToString(IkReason reason) {
  switch (reason) {
    case IkReason::kConverged:
      return "converged";
    case IkReason::kMaxIterations:
      return "max iterations";
    case IkReason::kUnreachable:
      return "unreachable";
    case IkReason::kInvalidInput:
      return "invalid input";
  }
  return "unknown";
}

const char* IkOptions::FirstInvalidField() const {
  if (max_iterations < 1) return "max_iterations";
  if (!FiniteInRange(tolerance_position_m, 0.0)) return "tolerance_position_m";
  if (!FiniteInRange(tolerance_rotation_rad, 0.0)) return "tolerance_rotation_rad";
  if (!FiniteInRange(gain, 0.0) || gain > 1.0) return "gain";
  if (!FiniteInRange(rotation_weight_m, 0.0)) return "rotation_weight_m";
  if (!FiniteInRange(singular_value_threshold, 0.0)) return "singular_value_threshold";
  if (!FiniteInRange(damping_max, 0.0)) return "damping_max";
  if (!FiniteInRange(max_step_revolute_rad, 0.0)) return "max_step_revolute_rad";
  if (!FiniteInRange(max_step_prismatic_m, 0.0)) return "max_step_prismatic_m";
  if (!std::isfinite(displacement_cap_tick_s) || displacement_cap_tick_s < 0.0) return "displacement_cap_tick_s";
  if (stall_iterations < 1) return "stall_iterations";
  if (!std::isfinite(stall_improvement) || stall_improvement < 0.0 || stall_improvement >= 1.0) {
    return "stall_improvement";
  }
  return nullptr;
}

void IkOptions::Validate() const {
  const char* field = FirstInvalidField();
  if (field == nullptr) return;
  const std::string name(field);
  std::ostringstream os;
  os << "IkOptions: " << name << " is ";
  if (name == "max_iterations") {
    os << max_iterations << ", expected >= 1";
  } else if (name == "stall_iterations") {
    os << stall_iterations << ", expected >= 1";
  } else if (name == "gain") {
    os << gain << ", expected in (0, 1]";
  } else if (name == "displacement_cap_tick_s") {
    os << displacement_cap_tick_s << ", expected >= 0 (0: no cap)";
  } else if (name == "stall_improvement") {
    os << stall_improvement << ", expected in [0, 1)";
  } else {
    const double value = name == "tolerance_position_m"       ? tolerance_position_m
                         : name == "tolerance_rotation_rad"   ? tolerance_rotation_rad
                         : name == "rotation_weight_m"        ? rotation_weight_m
                         : name == "singular_value_threshold" ? singular_value_threshold
                         : name == "damping_max"              ? damping_max
                         : name == "max_step_revolute_rad"    ? max_step_revolute_rad
                                                              : max_step_prismatic_m;
    os << value << ", expected a finite number > 0";
  }
  throw std::invalid_argument(os.str());
}

IkWorkspace::IkWorkspace(const kinematics::ChainModel& model)
    : num_joints(model.NumJoints()), chain(model), eigen(kinematics::kMaxJoints) {
  const int n = num_joints;
  q.setZero(n);
  dq.setZero(n);
  q_best.setZero(n);
  lower = model.LowerLimits();
  upper = model.UpperLimits();
  tmp.setZero(n);
  J_free.setZero(6, n);
  normal.setZero(std::min(n, 6), std::min(n, 6));
  rhs.setZero();
  free_index.setZero();
  free.fill(true);
  hit_limit.fill(false);
  hit_cap.fill(false);
  lower_is_cap.fill(false);
  upper_is_cap.fill(false);
}

IkStatus Solve(const ChainModel& model, const IkOptions& options, const frames::Pose& X_BT_target,
               const kinematics::JointRef& q_seed, IkWorkspace& ws, kinematics::JointOut q_out) {
  IkStatus status;
  status.reason = IkReason::kInvalidInput;
  if (!PrepareInputs(model, options, X_BT_target, q_seed, ws, q_out)) return status;
  const int n = model.NumJoints();

  Residual best{0.0, 0.0, std::numeric_limits<double>::infinity()};
  double reference_weighted = best.weighted;  // last value that counted as progress
  int stalled_for = 0;
  ws.q_best = ws.q;
  for (;;) {
    kinematics::ComputeJacobian(model, ws.q, ws.chain);  // ws.q is finite and of size N here
    const Vec6 e = frames::PoseErrorInBase(ws.chain.X_BT, X_BT_target);
    const Residual r = ResidualOf(options, e);
    if (WithinTolerance(options, r)) {
      status.reason = IkReason::kConverged;
      ws.q_best = ws.q;
      best = r;
      break;
    }
    if (r.weighted < best.weighted) {
      best = r;
      ws.q_best = ws.q;
    }
    if (r.weighted < reference_weighted * (1.0 - options.stall_improvement)) {
      reference_weighted = r.weighted;
      stalled_for = 0;
    } else if (++stalled_for >= options.stall_iterations) {
      status.reason = IkReason::kUnreachable;
      break;
    }
    if (status.iterations >= options.max_iterations) {
      status.reason = IkReason::kMaxIterations;
      break;
    }
    // Active set: freeze joints on a bound that the step pushes outwards, and re-solve without them.
    ws.free.fill(true);
    for (int pass = 0; pass <= n; ++pass) {
      status.min_singular_value = DampedStep(options, ws.chain.J_T, e, ws, status.damped);
      bool changed = false;
      for (int i = 0; i < n; ++i) {
        if (!ws.free[i]) continue;
        const bool out_low = ws.q[i] <= ws.lower[i] + kOnBound && ws.dq[i] < 0.0;
        const bool out_high = ws.q[i] >= ws.upper[i] - kOnBound && ws.dq[i] > 0.0;
        if (out_low || out_high) {
          ws.free[i] = false;
          MarkBound(ws, i, out_low ? ws.lower_is_cap[i] : ws.upper_is_cap[i]);
          changed = true;
        }
      }
      if (!changed) break;
    }
    ws.dq *= options.gain;
    CapStep(model, options, ws);
    if (!ws.dq.allFinite() || ws.dq.cwiseAbs().maxCoeff() == 0.0) {
      status.reason = IkReason::kUnreachable;  // nothing can move: every useful direction is blocked
      break;
    }
    ApplyStep(ws);
    ++status.iterations;
  }
  status.converged = status.reason == IkReason::kConverged;
  status.residual_position_m = best.position_m;
  status.residual_rotation_rad = best.rotation_rad;
  q_out = ws.q_best;
  FillBoundFlags(ws.q_best, ws, status);
  return status;
}

IkStatus StepOnce(const ChainModel& model, const IkOptions& options, const frames::Pose& X_BT_target,
                  const kinematics::JointRef& q, const kinematics::JointRef& alpha, IkWorkspace& ws,
                  kinematics::JointOut q_out) {
  IkStatus status;
  status.reason = IkReason::kInvalidInput;
  if (!PrepareInputs(model, options, X_BT_target, q, ws, q_out)) return status;
  if (alpha.size() != model.NumJoints() || !alpha.allFinite() || (alpha.array() < 0.0).any()) return status;

  kinematics::ComputeJacobian(model, ws.q, ws.chain);
  const Vec6 e = frames::PoseErrorInBase(ws.chain.X_BT, X_BT_target);
  ws.free.fill(true);
  status.min_singular_value = DampedStep(options, ws.chain.J_T, e, ws, status.damped);
  ws.dq.array() *= alpha.array();
  CapStep(model, options, ws);
  if (ws.dq.allFinite()) ApplyStep(ws);
  status.iterations = 1;

  kinematics::ForwardKinematics(model, ws.q, ws.chain);
  const Residual r = ResidualOf(options, frames::PoseErrorInBase(ws.chain.X_BT, X_BT_target));
  status.residual_position_m = r.position_m;
  status.residual_rotation_rad = r.rotation_rad;
  status.converged = WithinTolerance(options, r);
  status.reason = status.converged ? IkReason::kConverged : IkReason::kMaxIterations;
  q_out = ws.q;
  FillBoundFlags(ws.q, ws, status);
  return status;
}

}  // namespace hfv::ik
