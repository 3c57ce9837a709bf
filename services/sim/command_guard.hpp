// The safety layer of the sim's joint-command path (MISSION §7), as a pure class with no Bullet in it:
// - every command is checked: wrong size or any non-finite value -> rejected; a value outside the joint
//   limits -> rejected or clamped (LimitPolicy); each outcome is counted;
// - a watchdog on sim time: when no valid command has arrived for watchdog_s, the guard enters HOLD and
//   latches the measured pose once, at the moment the hold begins (it never re-latches while holding: a
//   re-latched measured pose lets a loaded arm sag); the next valid command ends the hold.
//
// Time is the caller's sim time in s (monotonic, no wall clock). Joint values are in joint-value units
// (rad for revolute, m for prismatic joints), in the order of the chain.
//
// Real-time safety: the constructor validates and throws std::invalid_argument; Submit and Update allocate
// nothing and never throw.
#pragma once

#include <cstdint>
#include <limits>

#include "kinematics/dh_chain.hpp"

namespace hfv::sim {

enum class LimitPolicy {
  kReject,  ///< a command with any value outside [lower, upper] is refused as a whole
  kClamp,   ///< such a command is clamped into the limits and used
};

struct CommandGuardParameters {
  kinematics::JointVector lower;  ///< joint limits, size N, lower <= upper
  kinematics::JointVector upper;
  double watchdog_s = 0.1;        ///< > 0: no valid command for this long (sim time) -> hold
  LimitPolicy limit_policy = LimitPolicy::kReject;
  /// Values up to this far outside a limit count as inside (and are clamped onto it), so that a command
  /// computed exactly at a limit is not refused for a rounding error; >= 0, joint-value units.
  double limit_tolerance = 1e-9;
};

enum class CommandVerdict {
  kAccepted,              ///< used as it is
  kClamped,               ///< out of limits, clamped and used (LimitPolicy::kClamp)
  kRejectedWrongSize,     ///< q.size() != N
  kRejectedNonFinite,     ///< a NaN or an infinity
  kRejectedOutOfLimits,   ///< out of limits (LimitPolicy::kReject)
};
const char* ToString(CommandVerdict verdict);
inline bool IsUsable(CommandVerdict v) { return v == CommandVerdict::kAccepted || v == CommandVerdict::kClamped; }

struct CommandGuardStatus {
  bool holding = false;
  /// Sim time at which the current (or the most recent) hold began; NaN before the first hold.
  double hold_started_s = std::numeric_limits<double>::quiet_NaN();
  /// Sim time of the last usable command (the construction time until the first).
  double last_command_s = 0.0;
  kinematics::JointVector hold_q;  ///< the pose latched when the hold began (valid after the first hold)
  std::uint64_t accepted_n = 0;
  std::uint64_t clamped_n = 0;
  std::uint64_t rejected_wrong_size_n = 0;
  std::uint64_t rejected_non_finite_n = 0;
  std::uint64_t rejected_out_of_limits_n = 0;
  std::uint64_t holds_n = 0;  ///< number of holds begun
};

class CommandGuard {
 public:
  /// Throws std::invalid_argument naming the field (sizes, finiteness, lower <= upper, watchdog_s > 0).
  /// The watchdog starts counting at start_s, as if a command had arrived then.
  explicit CommandGuard(CommandGuardParameters parameters, double start_s = 0.0);

  /// Checks q_cmd, received at sim time now_s. When usable, writes the command to servo (clamped when the
  /// policy says so) into q_out, feeds the watchdog and ends a hold; otherwise leaves q_out, the watchdog
  /// and the hold as they were. Counts the outcome. Real-time safe.
  CommandVerdict Submit(const kinematics::JointRef& q_cmd, double now_s, kinematics::JointVector& q_out);

  /// Call once per physics step, before the servo uses its setpoint, with the pose to hold if a hold
  /// begins now (the measured pose, or where the arm can stop: the owner decides). Returns true exactly when
  /// a hold begins on this call; the latched pose (q_measured clamped into the limits; a non-finite entry
  /// keeps the previous latch's value) is then in Status().hold_q. Real-time safe.
  bool Update(double now_s, const kinematics::JointRef& q_measured);

  /// Restarts the watchdog at now_s and ends any hold without counting a command (used when the owner
  /// resets the arm to an initial configuration).
  void Restart(double now_s);

  const CommandGuardStatus& Status() const { return status_; }
  const CommandGuardParameters& Parameters() const { return parameters_; }

 private:
  CommandGuardParameters parameters_;
  CommandGuardStatus status_;
};

}  // namespace hfv::sim
