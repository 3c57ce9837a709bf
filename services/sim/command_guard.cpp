#include "sim/command_guard.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace hfv::sim {

const char* ToString(CommandVerdict verdict) {
  switch (verdict) {
    case CommandVerdict::kAccepted: return "accepted";
    case CommandVerdict::kClamped: return "clamped";
    case CommandVerdict::kRejectedWrongSize: return "rejected: wrong size";
    case CommandVerdict::kRejectedNonFinite: return "rejected: not finite";
    case CommandVerdict::kRejectedOutOfLimits: return "rejected: out of limits";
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
  if (!std::isfinite(start_s)) {
    std::ostringstream os;
    os << "start_s = " << start_s << ", expected finite";
    throw std::invalid_argument("CommandGuard: " + os.str());
  }
  status_.hold_q = p.lower;
  status_.last_command_s = start_s;
}

CommandVerdict CommandGuard::Submit(const kinematics::JointRef& q_cmd, double now_s, kinematics::JointVector& q_out) {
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

}  // namespace hfv::sim
