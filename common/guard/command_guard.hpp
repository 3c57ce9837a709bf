// The safety layer of a joint-command path (hfv-sim's World, docs/METHOD.md §Safety), as a pure class with no
// Bullet in it:
// - every command is checked: wrong size or any non-finite value -> rejected; a value outside the joint
//   limits -> rejected or clamped (LimitPolicy); a step from the measured joints larger than the per-command
//   cap (max_step: the velocity caps over one command period, plus a margin) -> rejected; each outcome is
//   counted;
// - a watchdog on sim time: when no valid command has arrived for watchdog_s, the guard enters HOLD and
//   latches the measured pose once, at the moment the hold begins (it never re-latches while holding: a
//   re-latched measured pose lets a loaded arm sag); the next valid command ends the hold.
//
// Time is the caller's sim time in s (monotonic, no wall clock). Joint values are in joint-value units
// (rad for revolute, m for prismatic joints), in the order of the chain.
//
// Real-time safety: the constructor validates and throws std::invalid_argument; Submit and Update allocate
// nothing and never throw.
//
// ForceGuard (below) is the other half of the command path's safety: the depth rule that keeps a command from
// pushing the tip further into the skin once the predicted force would pass a guard level below f_max.
#pragma once

#include <cstdint>
#include <limits>

#include "kinematics/dh_chain.hpp"

namespace hfv::guard {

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
  /// Per-command step cap [joint-value units], size N with every entry > 0, or empty (off): a command with
  /// |q_cmd[i] - q_measured[i]| > max_step[i] for any joint (after clamping) is refused as a whole. hfv-sim sets
  /// it to the joints' velocity caps times one tick times (1 + sim.command_step_margin).
  kinematics::JointVector max_step;
};

/// The guard of `model`'s joint commands: its joint limits, the watchdog and limit policy, and, when
/// step_cap_factor > 0, a step cap of the joints' velocity caps times step_cap_factor * step_s * steps_per_tick
/// (one command period of `steps_per_tick` physics steps of `step_s` [s]); else no step cap.
CommandGuardParameters ChainGuardParameters(const kinematics::ChainModel& model, double watchdog_s,
                                            LimitPolicy limit_policy, double step_cap_factor, double step_s,
                                            int steps_per_tick);

enum class CommandVerdict {
  kAccepted,              ///< used as it is
  kClamped,               ///< out of limits, clamped and used (LimitPolicy::kClamp)
  kRejectedWrongSize,     ///< q.size() != N
  kRejectedNonFinite,     ///< a NaN or an infinity
  kRejectedOutOfLimits,   ///< out of limits (LimitPolicy::kReject)
  kRejectedStepTooLarge,  ///< a joint would move further than max_step from the measured joints in one command
  /// Set by the owner of a ForceGuard (World), never by CommandGuard: the command would have pushed the tip
  /// further into the skin than the force guard allows; its motion into the skin was cut back and the rest used.
  kForceLimited,
};
const char* ToString(CommandVerdict verdict);
inline bool IsUsable(CommandVerdict v) {
  return v == CommandVerdict::kAccepted || v == CommandVerdict::kClamped || v == CommandVerdict::kForceLimited;
}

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
  std::uint64_t rejected_step_n = 0;  ///< refused by the step cap
  std::uint64_t holds_n = 0;  ///< number of holds begun
};

class CommandGuard {
 public:
  /// Throws std::invalid_argument naming the field (sizes, finiteness, lower <= upper, watchdog_s > 0).
  /// The watchdog starts counting at start_s, as if a command had arrived then.
  explicit CommandGuard(CommandGuardParameters parameters, double start_s = 0.0);

  /// Checks q_cmd, received at sim time now_s, with the arm at q_measured (size N; used by the step cap only).
  /// When usable, writes the command to servo (clamped when the policy says so) into q_out, feeds the watchdog
  /// and ends a hold; otherwise leaves q_out, the watchdog and the hold as they were. Counts the outcome.
  /// Real-time safe.
  CommandVerdict Submit(const kinematics::JointRef& q_cmd, double now_s, const kinematics::JointRef& q_measured,
                        kinematics::JointVector& q_out) {
    return Check(q_cmd, now_s, &q_measured, q_out);
  }
  /// The same without a measured pose: every check but the step cap.
  CommandVerdict Submit(const kinematics::JointRef& q_cmd, double now_s, kinematics::JointVector& q_out) {
    return Check(q_cmd, now_s, nullptr, q_out);
  }

  /// Call once per physics step, before the servo uses its setpoint, with the pose to hold if a hold
  /// begins now (the measured pose, or where the arm can stop: the owner decides). Returns true exactly when
  /// a hold begins on this call; the latched pose (q_measured clamped into the limits; a non-finite entry
  /// keeps the previous latch's value) is then in Status().hold_q. Real-time safe.
  bool Update(double now_s, const kinematics::JointRef& q_measured);

  /// Begins a hold now (unless one is on), latching q_measured as Update does: for the owner's own reasons (a
  /// refused commander). Ends like any hold, with the next usable command. Returns true when a hold began.
  /// Real-time safe.
  bool BeginHold(double now_s, const kinematics::JointRef& q_measured);

  /// Restarts the watchdog at now_s and ends any hold without counting a command (used when the owner
  /// resets the arm to an initial configuration).
  void Restart(double now_s);

  const CommandGuardStatus& Status() const { return status_; }
  const CommandGuardParameters& Parameters() const { return parameters_; }

 private:
  CommandVerdict Check(const kinematics::JointRef& q_cmd, double now_s, const kinematics::JointRef* q_measured,
                       kinematics::JointVector& q_out);

  CommandGuardParameters parameters_;
  CommandGuardStatus status_;
};

/// The force guard's rule (docs/FAULTS.md, docs/METHOD.md §Safety: it acts before f_max, predictively, from
/// force and approach speed), as pure arithmetic along the skin normal, with no kinematics in it: the owner (World)
/// measures and turns the allowed depth into joint values.
///
/// Depth d [m] is the tip's position below the skin top along the skin's inward normal (> 0 in the skin);
/// the approach speed v = dd/dt. With the skin's stiffness k, the force predicted `horizon_s` ahead is
///   f_pred(v) = f_now + k (max(0, d_now + v h) - max(0, d_now))     (v >= 0; f_now out of contact is 0)
/// i.e. "force + k * approach speed * horizon", the gap to the skin taken off when out of contact. A command
/// that ends `command_s` from now at depth d_cmd approaches at v_cmd = (d_cmd - d_now) / command_s. The guard
/// allows the largest d_cmd whose f_pred(v_cmd) <= guard_n:
///   budget  b = (guard_n - f_now) / k - min(0, d_now)     (depth left before the guard level)
///   d_allow = d_now + max(0, b) * command_s / horizon_s
/// and d_allow = d_now (no deeper than now) when the measured approach speed alone already predicts more than
/// guard_n. With horizon_s >= command_s the allowed depth never passes the static depth of the guard level
/// (f_now + k (d_allow - d_now) <= guard_n). Commands that go no deeper than d_allow (retreats, moves along the
/// skin) are not touched.
struct ForceGuardParameters {
  /// Guard level [N], > 0 (the config keeps it between f_d and f_max). 0 or less: the guard is off.
  double guard_n = 0.0;
  double horizon_s = 0.1;             ///< > 0: the prediction's look-ahead [s]
  double stiffness_n_per_m = 500.0;   ///< > 0: the skin's k [N/m]
  /// A command up to this much deeper than d_allow counts as within it [m], >= 0 (rounding of FK).
  double depth_tolerance_m = 1e-7;
};

struct ForceGuardStatus {
  std::uint64_t checked_n = 0;   ///< usable commands the rule was applied to
  std::uint64_t limited_n = 0;   ///< of those, commands that went deeper than allowed and were cut back
  double last_limited_s = std::numeric_limits<double>::quiet_NaN();  ///< sim time of the last one; NaN if none
  double first_limited_s = std::numeric_limits<double>::quiet_NaN();
  double max_excess_m = 0.0;     ///< the deepest cut: d_cmd - d_allow [m]
};

class ForceGuard {
 public:
  /// Throws std::invalid_argument naming the field (guard_n finite; horizon_s, stiffness_n_per_m finite and > 0;
  /// depth_tolerance_m finite and >= 0).
  explicit ForceGuard(ForceGuardParameters parameters);

  bool Enabled() const { return parameters_.guard_n > 0.0; }

  /// Predicted force [N] horizon_s ahead from the force now, the depth now and an approach speed (see above).
  /// Real-time safe.
  double PredictedForce(double f_now_n, double depth_now_m, double approach_speed_m_s) const;

  /// The deepest allowed end depth of a command lasting command_s (> 0), from the measured force, depth and
  /// approach speed (see above). +infinity when the guard is off. Real-time safe.
  double AllowedDepth(double f_now_n, double depth_now_m, double approach_speed_now_m_s, double command_s) const;

  /// Counts one checked command; `limited` when its depth was cut back by `excess_m` at sim time now_s.
  void Count(bool limited, double excess_m, double now_s);

  const ForceGuardStatus& Status() const { return status_; }
  const ForceGuardParameters& Parameters() const { return parameters_; }

 private:
  ForceGuardParameters parameters_;
  ForceGuardStatus status_;
};

}  // namespace hfv::guard
