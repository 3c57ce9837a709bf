#include "control/controller_hold.hpp"

#include <gtest/gtest.h>

namespace hfv::control {
namespace {

using enums::ControlMode;
using enums::HoldReason;
using enums::Value;
using frames::Pose;

constexpr std::uint32_t kServo = Value(ControlMode::kServo);
constexpr std::uint32_t kHome = Value(ControlMode::kHome);
constexpr std::uint32_t kRetract = Value(ControlMode::kRetract);
constexpr std::uint32_t kHoldMode = Value(ControlMode::kHold);

Pose At(double x) {
  Pose p = Pose::Identity();
  p.translation() = frames::Vec3(x, 0.0, 0.0);
  return p;
}

// A tick whose law serves (no hold asked) at the measured pose X_RT.
ControllerHoldInput Serving(const Pose& X_RT, bool first_tick = false) {
  ControllerHoldInput in;
  in.first_tick = first_tick;
  in.pose_known = true;
  in.X_RT = X_RT;
  in.directive_mode = kServo;
  return in;
}

ControllerHoldInput Holding(HoldReason reason, const Pose& X_RT, bool first_tick = false) {
  ControllerHoldInput in = Serving(X_RT, first_tick);
  in.law_holds = true;
  in.law_reason = Value(reason);
  return in;
}

TEST(ControllerHold, StartsHoldingTheGivenPose) {
  const ControllerHold h(At(9.0));
  EXPECT_TRUE(h.holding());
  EXPECT_EQ(h.reason(), Value(HoldReason::kStartup));
  EXPECT_EQ(h.X_hold().translation().x(), 9.0);
  EXPECT_EQ(h.holds(), 0u);
}

TEST(ControllerHold, FirstTickLatchesTheMeasuredPoseThoughItStartsHolding) {
  ControllerHold h(At(9.0));
  const ControllerHoldOutcome o = h.Step(Holding(HoldReason::kStartup, At(1.0), /*first_tick=*/true));
  EXPECT_TRUE(o.holding);
  EXPECT_EQ(o.X_hold.translation().x(), 1.0);  // never the config's home pose
  EXPECT_EQ(o.mode, kHoldMode);
  EXPECT_EQ(h.holds(), 1u);
  EXPECT_FALSE(o.hold_began);  // the same reason it started with: no new log line
}

TEST(ControllerHold, LatchesOnceWhenTheHoldBeginsAndKeepsThePoseWhileItLasts) {
  ControllerHold h(At(9.0));
  EXPECT_FALSE(h.Step(Serving(At(1.0), true)).holding);
  const ControllerHoldOutcome begin = h.Step(Holding(HoldReason::kFeaturesInvalid, At(2.0)));
  EXPECT_TRUE(begin.holding);
  EXPECT_TRUE(begin.hold_began);
  EXPECT_EQ(begin.X_hold.translation().x(), 2.0);
  // The tool keeps moving (the measured pose drifts): the hold keeps the pose it latched, whatever the reason.
  const ControllerHoldOutcome same = h.Step(Holding(HoldReason::kFeaturesInvalid, At(3.0)));
  EXPECT_EQ(same.X_hold.translation().x(), 2.0);
  EXPECT_FALSE(same.hold_began);
  const ControllerHoldOutcome other = h.Step(Holding(HoldReason::kForceUnhealthy, At(4.0)));
  EXPECT_EQ(other.X_hold.translation().x(), 2.0);
  EXPECT_TRUE(other.hold_began);  // a new reason is logged, but latches nothing
  EXPECT_EQ(other.reason, Value(HoldReason::kForceUnhealthy));
  EXPECT_EQ(h.holds(), 1u);
}

TEST(ControllerHold, ServingEndsTheHoldAndTheNextHoldLatchesAnew) {
  ControllerHold h(At(9.0));
  h.Step(Holding(HoldReason::kStartup, At(1.0), true));
  const ControllerHoldOutcome end = h.Step(Serving(At(2.0)));
  EXPECT_FALSE(end.holding);
  EXPECT_TRUE(end.hold_ended);
  EXPECT_EQ(end.mode, kServo);
  EXPECT_EQ(end.reason, Value(HoldReason::kNone));
  EXPECT_FALSE(h.holding());
  EXPECT_FALSE(h.Step(Serving(At(3.0))).hold_ended);
  const ControllerHoldOutcome again = h.Step(Holding(HoldReason::kInvalidInput, At(4.0)));
  EXPECT_EQ(again.X_hold.translation().x(), 4.0);
  EXPECT_EQ(h.holds(), 2u);
}

TEST(ControllerHold, AnUnknownPoseKeepsTheLatchedOne) {
  ControllerHold h(At(9.0));
  h.Step(Serving(At(1.0), true));
  ControllerHoldInput in = Holding(HoldReason::kInvalidInput, At(5.0));
  in.pose_known = false;  // forward kinematics failed
  const ControllerHoldOutcome o = h.Step(in);
  EXPECT_TRUE(o.holding);
  EXPECT_EQ(o.X_hold.translation().x(), 9.0);
  EXPECT_EQ(h.holds(), 1u);
}

TEST(ControllerHold, TheLawsReasonComesFirstThenStaleInputThenAForeignWriter) {
  ControllerHold h(At(9.0));
  h.Step(Serving(At(1.0), true));
  ControllerHoldInput in = Holding(HoldReason::kFeaturesInvalid, At(2.0));
  in.stale_reason = Value(HoldReason::kStaleInput);
  in.foreign_writer = true;
  EXPECT_EQ(h.Step(in).reason, Value(HoldReason::kFeaturesInvalid));
  in.law_holds = false;
  EXPECT_EQ(h.Step(in).reason, Value(HoldReason::kStaleInput));
  in.stale_reason = Value(HoldReason::kNone);
  const ControllerHoldOutcome foreign = h.Step(in);
  EXPECT_TRUE(foreign.holding);
  EXPECT_EQ(foreign.reason, Value(HoldReason::kForeignWriter));
  EXPECT_EQ(foreign.mode, kHoldMode);
  EXPECT_EQ(foreign.X_hold.translation().x(), 2.0);  // latched when the first of the three began
}

TEST(ControllerHold, StaleInputHoldsALawThatServes) {
  ControllerHold h(At(9.0));
  h.Step(Serving(At(1.0), true));
  ControllerHoldInput in = Serving(At(2.0));
  in.stale_reason = Value(HoldReason::kStaleInput);
  const ControllerHoldOutcome o = h.Step(in);
  EXPECT_TRUE(o.holding);
  EXPECT_TRUE(o.hold_began);
  EXPECT_EQ(o.X_hold.translation().x(), 2.0);
}

TEST(ControllerHold, TheModeIsTheDirectivesOnlyWhileServing) {
  ControllerHold h(At(9.0));
  ControllerHoldInput in = Serving(At(1.0), true);
  in.directive_mode = kRetract;
  EXPECT_EQ(h.Step(in).mode, kRetract);
  in.law_holds = true;
  in.law_reason = Value(HoldReason::kDirective);
  EXPECT_EQ(h.Step(in).mode, kHoldMode);
}

TEST(ControllerHold, DirectiveChanges) {
  ControllerHold h(At(9.0));
  DirectiveChange c = h.Directive(kHome, -1);
  EXPECT_TRUE(c.changed);
  EXPECT_TRUE(c.new_spot);  // the first directive is always new
  EXPECT_FALSE(c.new_attempt);
  EXPECT_FALSE(h.Directive(kHome, -1).changed);
  c = h.Directive(kServo, 0);
  EXPECT_TRUE(c.new_attempt);
  EXPECT_TRUE(c.new_spot);
  EXPECT_FALSE(h.Directive(kServo, 0).changed);  // the same directive again: nothing starts again
  c = h.Directive(kRetract, 0);
  EXPECT_TRUE(c.retract);
  EXPECT_FALSE(c.new_spot);
  c = h.Directive(kServo, 0);  // a retry of the same spot: a new attempt, the spot's estimate kept
  EXPECT_TRUE(c.new_attempt);
  EXPECT_FALSE(c.new_spot);
  EXPECT_FALSE(c.retract);
  c = h.Directive(kServo, 1);
  EXPECT_TRUE(c.new_spot);
  EXPECT_TRUE(c.new_attempt);
}

}  // namespace
}  // namespace hfv::control
