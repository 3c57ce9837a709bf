#include "guard/command_guard.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace hfv::guard {

CommandGuardParameters ChainGuardParameters(const kinematics::ChainModel& model, double watchdog_s,
                                            LimitPolicy limit_policy, double step_cap_factor, double step_s,
                                            int steps_per_tick) {
  CommandGuardParameters g;
  g.lower = model.LowerLimits();
  g.upper = model.UpperLimits();
  g.watchdog_s = watchdog_s;
  g.limit_policy = limit_policy;
  if (step_cap_factor > 0.0) g.max_step = model.VelocityLimits() * (step_cap_factor * step_s * steps_per_tick);
  return g;
}

const char* ToString(CommandVerdict verdict) {
  switch (verdict) {
    case CommandVerdict::kAccepted: return "accepted";
    case CommandVerdict::kClamped: return "clamped";
    case CommandVerdict::kRejectedWrongSize: return "rejected: wrong size";
    case CommandVerdict::kRejectedNonFinite: return "rejected: not finite";
    case CommandVerdict::kRejectedOutOfLimits: return "rejected: out of limits";
    case CommandVerdict::kRejectedStepTooLarge: return "rejected: step larger than the per-command cap";
    case CommandVerdict::kForceLimited: return "force-limited: motion into the skin cut back";
  }
  return "unknown";
}

CommandGuard::CommandGuard(CommandGuardParameters parameters, double start_s) : parameters_(std::move(parameters)) {
  const auto& p = parameters_;
  auto fail = [](const std::string& what) { throw std::invalid_argument("CommandGuardParameters." + what); };
  if (p.lower.size() < 1 || p.lower.size() != p.upper.size()) {
    std::ostringstream os;
    os << "upper.size() = " << p.upper.size() << ", expected lower.size() = " << p.lower.size() << " >= 1";
    fail(os.str());
  }
  for (Eigen::Index i = 0; i < p.lower.size(); ++i) {
    if (!std::isfinite(p.lower[i]) || !std::isfinite(p.upper[i]) || p.lower[i] > p.upper[i]) {
      std::ostringstream os;
      os << "lower/upper[" << i << "] = " << p.lower[i] << " / " << p.upper[i] << ", expected finite with lower <= upper";
      fail(os.str());
    }
  }
  if (!std::isfinite(p.watchdog_s) || p.watchdog_s <= 0.0) {
    std::ostringstream os;
    os << "watchdog_s = " << p.watchdog_s << ", expected finite and > 0";
    fail(os.str());
  }
  if (!std::isfinite(p.limit_tolerance) || p.limit_tolerance < 0.0) {
    std::ostringstream os;
    os << "limit_tolerance = " << p.limit_tolerance << ", expected finite and >= 0";
    fail(os.str());
  }
  if (p.max_step.size() != 0) {
    if (p.max_step.size() != p.lower.size()) {
      std::ostringstream os;
      os << "max_step.size() = " << p.max_step.size() << ", expected 0 (off) or lower.size() = " << p.lower.size();
      fail(os.str());
    }
    for (Eigen::Index i = 0; i < p.max_step.size(); ++i) {
      if (!std::isfinite(p.max_step[i]) || p.max_step[i] <= 0.0) {
        std::ostringstream os;
        os << "max_step[" << i << "] = " << p.max_step[i] << ", expected finite and > 0";
        fail(os.str());
      }
    }
  }
  if (!std::isfinite(start_s)) {
    std::ostringstream os;
    os << "start_s = " << start_s << ", expected finite";
    throw std::invalid_argument("CommandGuard: " + os.str());
  }
  status_.hold_q = p.lower;
  status_.last_command_s = start_s;
}

CommandVerdict CommandGuard::Check(const kinematics::JointRef& q_cmd, double now_s,
                                   const kinematics::JointRef* q_measured, kinematics::JointVector& q_out) {
  const auto& p = parameters_;
  const Eigen::Index n = p.lower.size();
  if (q_cmd.size() != n) {
    ++status_.rejected_wrong_size_n;
    return CommandVerdict::kRejectedWrongSize;
  }
  if (!q_cmd.allFinite()) {
    ++status_.rejected_non_finite_n;
    return CommandVerdict::kRejectedNonFinite;
  }
  bool outside = false;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (q_cmd[i] < p.lower[i] - p.limit_tolerance || q_cmd[i] > p.upper[i] + p.limit_tolerance) outside = true;
  }
  if (outside && p.limit_policy == LimitPolicy::kReject) {
    ++status_.rejected_out_of_limits_n;
    return CommandVerdict::kRejectedOutOfLimits;
  }
  if (p.max_step.size() == n && q_measured != nullptr) {
    for (Eigen::Index i = 0; i < n; ++i) {
      const double q = std::min(std::max(q_cmd[i], p.lower[i]), p.upper[i]);
      // A measured value that is not finite (or missing) gives no reference: the step cannot be judged, refuse.
      const double from = i < q_measured->size() ? (*q_measured)[i] : std::numeric_limits<double>::quiet_NaN();
      if (!(std::abs(q - from) <= p.max_step[i])) {
        ++status_.rejected_step_n;
        return CommandVerdict::kRejectedStepTooLarge;
      }
    }
  }
  q_out.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) q_out[i] = std::min(std::max(q_cmd[i], p.lower[i]), p.upper[i]);
  status_.last_command_s = now_s;
  status_.holding = false;
  if (outside) {
    ++status_.clamped_n;
    return CommandVerdict::kClamped;
  }
  ++status_.accepted_n;
  return CommandVerdict::kAccepted;
}

bool CommandGuard::Update(double now_s, const kinematics::JointRef& q_measured) {
  if (status_.holding) return false;
  // The tolerance absorbs the rounding of sim times built from integer step counts.
  if (now_s - status_.last_command_s < parameters_.watchdog_s - 1e-9) return false;
  return BeginHold(now_s, q_measured);
}

bool CommandGuard::BeginHold(double now_s, const kinematics::JointRef& q_measured) {
  if (status_.holding) return false;
  const auto& p = parameters_;
  const Eigen::Index n = p.lower.size();
  status_.hold_q.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double q = (i < q_measured.size() && std::isfinite(q_measured[i])) ? q_measured[i] : status_.hold_q[i];
    status_.hold_q[i] = std::min(std::max(q, p.lower[i]), p.upper[i]);
  }
  status_.holding = true;
  status_.hold_started_s = now_s;
  ++status_.holds_n;
  return true;
}

void CommandGuard::Restart(double now_s) {
  status_.holding = false;
  status_.last_command_s = now_s;
}

ForceGuard::ForceGuard(ForceGuardParameters parameters) : parameters_(parameters) {
  const auto& p = parameters_;
  auto fail = [](const std::string& field, double v, const char* expected) {
    std::ostringstream os;
    os << "ForceGuardParameters." << field << " = " << v << ", expected " << expected;
    throw std::invalid_argument(os.str());
  };
  if (!std::isfinite(p.guard_n)) fail("guard_n", p.guard_n, "finite (<= 0: off)");
  if (!std::isfinite(p.horizon_s) || p.horizon_s <= 0.0) fail("horizon_s", p.horizon_s, "finite and > 0");
  if (!std::isfinite(p.stiffness_n_per_m) || p.stiffness_n_per_m <= 0.0) {
    fail("stiffness_n_per_m", p.stiffness_n_per_m, "finite and > 0");
  }
  if (!std::isfinite(p.depth_tolerance_m) || p.depth_tolerance_m < 0.0) {
    fail("depth_tolerance_m", p.depth_tolerance_m, "finite and >= 0");
  }
}

double ForceGuard::PredictedForce(double f_now_n, double depth_now_m, double approach_speed_m_s) const {
  const double k = parameters_.stiffness_n_per_m;
  const double v = std::max(0.0, approach_speed_m_s);
  const double ahead = std::max(0.0, depth_now_m + v * parameters_.horizon_s);
  return std::max(0.0, f_now_n) + k * (ahead - std::max(0.0, depth_now_m));
}

double ForceGuard::AllowedDepth(double f_now_n, double depth_now_m, double approach_speed_now_m_s,
                                double command_s) const {
  const auto& p = parameters_;
  if (!Enabled()) return std::numeric_limits<double>::infinity();
  // Not finite inputs: allow nothing deeper than now (a NaN depth gives NaN, which the caller treats as "no
  // deeper": every comparison with it fails).
  if (!std::isfinite(f_now_n) || !std::isfinite(approach_speed_now_m_s)) return depth_now_m;
  // The arm is already coming in fast enough to pass the guard level on its own: no deeper than now.
  if (PredictedForce(f_now_n, depth_now_m, approach_speed_now_m_s) > p.guard_n) return depth_now_m;
  const double budget_m = (p.guard_n - std::max(0.0, f_now_n)) / p.stiffness_n_per_m - std::min(0.0, depth_now_m);
  const double t = std::max(command_s, 1e-9);
  return depth_now_m + std::max(0.0, budget_m) * t / p.horizon_s;
}

void ForceGuard::Count(bool limited, double excess_m, double now_s) {
  ++status_.checked_n;
  if (!limited) return;
  ++status_.limited_n;
  if (std::isnan(status_.first_limited_s)) status_.first_limited_s = now_s;
  status_.last_limited_s = now_s;
  status_.max_excess_m = std::max(status_.max_excess_m, excess_m);
}

}  // namespace hfv::guard
