#include "control/controller_hold.hpp"

namespace hfv::control {
namespace {

constexpr std::uint32_t kNone = enums::Value(enums::HoldReason::kNone);
constexpr std::uint32_t kForeignWriter = enums::Value(enums::HoldReason::kForeignWriter);

}  // namespace

DirectiveChange ControllerHold::Directive(std::uint32_t mode, long spot) {
  DirectiveChange c;
  if (mode == mode_ && spot == spot_) return c;
  c.changed = true;
  c.new_attempt = mode == enums::Value(enums::ControlMode::kServo);
  c.new_spot = spot != spot_;
  c.retract = mode == enums::Value(enums::ControlMode::kRetract);
  mode_ = mode;
  spot_ = spot;
  return c;
}

ControllerHoldOutcome ControllerHold::Step(const ControllerHoldInput& in) {
  std::uint32_t reason = in.law_holds ? in.law_reason : kNone;
  if (!in.law_holds && in.stale_reason != kNone) reason = in.stale_reason;
  if (reason == kNone && in.foreign_writer) reason = kForeignWriter;
  ControllerHoldOutcome o;
  o.holding = in.law_holds || reason != kNone;
  if (o.holding) {
    o.hold_began = !holding_ || reason != reason_;
    if (!holding_ || in.first_tick) {  // latch once, when the hold begins (holding_ starts true: also tick 1)
      if (in.pose_known) X_hold_ = in.X_RT;
      holding_ = true;
      holds_++;
    }
    reason_ = reason;
    o.reason = reason;
    o.mode = enums::Value(enums::ControlMode::kHold);
    o.X_hold = X_hold_;
    return o;
  }
  o.hold_ended = holding_;
  holding_ = false;
  reason_ = kNone;
  o.mode = in.directive_mode;
  return o;
}

}  // namespace hfv::control
