// The safety core of hfv-controller (docs/METHOD.md §Safety), without DDS: which directive a tick serves, whether
// the tick holds and why, and the pose a hold latches.
//
// Per tick, after the mode's law has run:
//   reason  = the law's own hold reason if it asked to hold (features or spot target invalid, force unhealthy, a
//             non-finite input or a bad law status, no directive yet, a HOLD directive);
//             else the staleness reason of the inputs (realtime), if any;
//             else HOLD_FOREIGN_WRITER when a second writer's directive is refused;
//             else none.
//   hold    = reason != none. A hold latches the measured tool pose once, when it begins (and on the first tick
//             served: a (re)started controller starts holding, never at the config's home pose), and keeps the
//             latched pose while it lasts, whatever its reason becomes; the pose is kept when it is not known
//             (forward kinematics failed). Not holding ends the hold.
//   mode    = MODE_HOLD while holding, else the directive's mode.
// Hold reasons and modes are the wire values (enums/wire_enums.hpp).
//
// Real-time safety: allocates nothing, never throws.
#pragma once

#include <cstdint>

#include "enums/wire_enums.hpp"
#include "frames/frames.hpp"

namespace hfv::control {

/// What is new in a tick's directive (mode, target spot), against the directive of the tick before.
struct DirectiveChange {
  bool changed = false;      ///< the mode or the spot differs
  bool new_attempt = false;  ///< changed, to MODE_SERVO: the servo state starts again (the skin is found anew)
  bool new_spot = false;     ///< another spot: its refined normal, estimate and plate roll start again
  bool retract = false;      ///< changed, to MODE_RETRACT: the retract goal is latched from the current pose
};

/// One tick's facts for the hold decision.
struct ControllerHoldInput {
  bool law_holds = false;           ///< the mode's law (or the missing directive) asks to hold
  std::uint32_t law_reason = 0;     ///< its reason (HoldReason) when it does
  std::uint32_t stale_reason = 0;   ///< HoldReason of stale inputs (realtime), kNone (0) when fresh
  bool foreign_writer = false;      ///< a second writer's directive is refused this tick
  bool first_tick = false;          ///< the first tick this controller serves
  bool pose_known = false;          ///< X_RT is the measured tool pose (false: forward kinematics failed)
  frames::Pose X_RT = frames::Pose::Identity();
  std::uint32_t directive_mode = 0;  ///< the directive's ControlMode
};

struct ControllerHoldOutcome {
  bool holding = false;
  std::uint32_t reason = 0;  ///< HoldReason (kNone when not holding)
  std::uint32_t mode = 0;    ///< MODE_HOLD while holding, else the directive's mode
  frames::Pose X_hold = frames::Pose::Identity();  ///< the pose held (valid while holding)
  bool hold_began = false;    ///< this tick starts a hold, or changes its reason (logged)
  bool hold_ended = false;    ///< this tick ends a hold (logged)
};

/// The controller's hold latch and its directive memory across ticks.
class ControllerHold {
 public:
  /// `X_hold` is held until the first tick latches the measured pose.
  explicit ControllerHold(const frames::Pose& X_hold) : X_hold_(X_hold) {}

  /// The directive of this tick against the one before (the first tick's is always a change).
  DirectiveChange Directive(std::uint32_t mode, long spot);

  /// One tick's hold decision; updates the latch.
  ControllerHoldOutcome Step(const ControllerHoldInput& in);

  bool holding() const { return holding_; }
  std::uint32_t reason() const { return reason_; }
  const frames::Pose& X_hold() const { return X_hold_; }
  std::uint64_t holds() const { return holds_; }  ///< holds begun (the first tick's counts)

 private:
  frames::Pose X_hold_;
  bool holding_ = true;  // a (re)started controller holds until its first consistent inputs
  std::uint32_t reason_ = enums::Value(enums::HoldReason::kStartup);
  std::uint64_t holds_ = 0;
  std::uint32_t mode_ = 0xffffffffu;  // no directive yet
  long spot_ = -2;
};

}  // namespace hfv::control
