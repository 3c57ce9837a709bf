#include "ik/ik_hold.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace hfv::ik {
namespace {

using enums::HoldReason;
using enums::Value;
using kinematics::JointVector;

JointVector Joints(double v) {
  JointVector q(6);
  q.setConstant(v);
  return q;
}

IkStatus Converged() {
  IkStatus st;
  st.converged = true;
  st.reason = IkReason::kConverged;
  return st;
}

// One tick's facts and the solver it would call.
struct Tick {
  JointVector q_measured = Joints(1.0);
  JointVector q_solved = Joints(0.0);
  IkHoldInput in;
  IkStatus status = Converged();
  double solution = 2.0;
  int solves = 0;

  explicit Tick(std::uint64_t tick, bool first = false) {
    in.tick = tick;
    in.first_tick = first;
    in.target_valid = true;
    in.target_finite = true;
  }
  IkHoldOutcome Run(IkHold* h, bool single_step = false) {
    in.q_measured = &q_measured;
    in.q_solved = &q_solved;
    return h->Step(in, single_step, [&] {
      ++solves;
      q_solved = Joints(solution);
      return status;
    });
  }
};

TEST(IkHold, SolvesAndCommandsTheSolution) {
  IkHold h(Joints(9.0), 16);
  Tick t(0, true);
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_FALSE(o.hold);
  EXPECT_TRUE(o.solved);
  EXPECT_EQ(t.solves, 1);
  EXPECT_EQ((*o.command)[0], 2.0);
  EXPECT_FALSE(h.holding());
}

TEST(IkHold, TheFirstReasonThatAppliesWinsAndNoneSolves) {
  IkHold h(Joints(9.0), 16);
  Tick t(0, true);
  t.in.stale_reason = Value(HoldReason::kStaleInput);
  t.in.foreign_writer = true;
  t.in.target_valid = false;
  t.q_measured[2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(t.Run(&h).reason, Value(HoldReason::kStaleInput));
  t.in.stale_reason = Value(HoldReason::kNone);
  EXPECT_EQ(t.Run(&h).reason, Value(HoldReason::kInvalidInput));
  t.q_measured[2] = 1.0;
  EXPECT_EQ(t.Run(&h).reason, Value(HoldReason::kForeignWriter));
  t.in.foreign_writer = false;
  EXPECT_EQ(t.Run(&h).reason, Value(HoldReason::kDirective));
  t.in.target_valid = true;
  t.in.target_finite = false;
  EXPECT_EQ(t.Run(&h).reason, Value(HoldReason::kInvalidInput));
  EXPECT_EQ(t.solves, 0);
  t.in.target_finite = true;
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_FALSE(o.hold);
  EXPECT_EQ(t.solves, 1);
}

TEST(IkHold, TheFirstTickLatchesTheMeasuredJointsNotTheStartVector) {
  IkHold h(Joints(9.0), 16);
  Tick t(0, true);
  t.in.target_valid = false;
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_TRUE(o.hold);
  EXPECT_EQ((*o.command)[0], 1.0);
  EXPECT_EQ(h.holds(), 1u);
}

TEST(IkHold, AHoldLatchesOnceWhenItBeginsAndKeepsTheJointsWhileItLasts) {
  IkHold h(Joints(9.0), 16);
  Tick t(0, true);
  t.Run(&h);
  t.in.first_tick = false;
  t.in.target_valid = false;
  t.q_measured = Joints(3.0);
  IkHoldOutcome o = t.Run(&h);
  EXPECT_TRUE(o.hold);
  EXPECT_EQ((*o.command)[0], 3.0);
  t.q_measured = Joints(4.0);  // the arm keeps moving: the command stays where the hold began
  t.in.target_valid = true;
  t.in.target_finite = false;  // another reason: still the same latch
  o = t.Run(&h);
  EXPECT_TRUE(o.hold);
  EXPECT_EQ((*o.command)[0], 3.0);
  EXPECT_EQ(h.holds(), 1u);
  t.in.target_finite = true;
  o = t.Run(&h);
  EXPECT_FALSE(o.hold);
  EXPECT_EQ((*o.command)[0], 2.0);
  t.in.target_valid = false;
  t.q_measured = Joints(5.0);
  o = t.Run(&h);
  EXPECT_EQ((*o.command)[0], 5.0);  // a new hold latches anew
  EXPECT_EQ(h.holds(), 2u);
}

TEST(IkHold, NonFiniteJointsKeepTheLastCommand) {
  IkHold h(Joints(9.0), 16);
  Tick t(0, true);
  t.Run(&h);  // commands 2.0
  t.in.first_tick = false;
  t.q_measured[0] = std::numeric_limits<double>::infinity();
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_TRUE(o.hold);
  EXPECT_EQ(o.reason, Value(HoldReason::kInvalidInput));
  EXPECT_EQ((*o.command)[0], 2.0);
}

TEST(IkHold, JoiningARunningLoopHoldsTheRejoinTicksFirst) {
  IkHold h(Joints(9.0), 3);
  Tick t(100, true);
  IkHoldOutcome o = t.Run(&h);
  EXPECT_TRUE(o.rejoined);
  EXPECT_EQ(o.reason, Value(HoldReason::kStartup));
  EXPECT_EQ((*o.command)[0], 1.0);
  t.in.first_tick = false;
  for (int k = 0; k < 2; ++k) {
    t.q_measured = Joints(7.0);
    o = t.Run(&h);
    EXPECT_FALSE(o.rejoined);
    EXPECT_EQ(o.reason, Value(HoldReason::kStartup));
    EXPECT_EQ((*o.command)[0], 1.0);
  }
  EXPECT_EQ(t.solves, 0);
  o = t.Run(&h);
  EXPECT_FALSE(o.hold);
  EXPECT_EQ(t.solves, 1);
  EXPECT_EQ(h.holds(), 1u);
}

TEST(IkHold, StartingAtTickZeroIsNoRejoin) {
  IkHold h(Joints(9.0), 3);
  Tick t(0, true);
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_FALSE(o.rejoined);
  EXPECT_FALSE(o.hold);
}

TEST(IkHold, SolveVerdicts) {
  IkStatus st = Converged();
  EXPECT_EQ(IkHold::SolveVerdict(st, false), Value(HoldReason::kNone));
  st.reason = IkReason::kInvalidInput;
  EXPECT_EQ(IkHold::SolveVerdict(st, false), Value(HoldReason::kInvalidInput));
  EXPECT_EQ(IkHold::SolveVerdict(st, true), Value(HoldReason::kInvalidInput));
  st.reason = IkReason::kUnreachable;
  EXPECT_EQ(IkHold::SolveVerdict(st, false), Value(HoldReason::kUnreachable));
  EXPECT_EQ(IkHold::SolveVerdict(st, true), Value(HoldReason::kNone));  // the one step is the command
  st.reason = IkReason::kMaxIterations;
  st.converged = false;
  EXPECT_EQ(IkHold::SolveVerdict(st, false), Value(HoldReason::kNotConverged));
  EXPECT_EQ(IkHold::SolveVerdict(st, true), Value(HoldReason::kNone));
  st.displacement_capped = true;  // capped by the per-tick velocity: the step toward it is the command
  EXPECT_EQ(IkHold::SolveVerdict(st, false), Value(HoldReason::kNone));
}

TEST(IkHold, ASolveThatFailsHoldsTheMeasuredJoints) {
  IkHold h(Joints(9.0), 3);
  Tick t(0, true);
  t.Run(&h);
  t.in.first_tick = false;
  t.status.reason = IkReason::kUnreachable;
  t.q_measured = Joints(6.0);
  const IkHoldOutcome o = t.Run(&h);
  EXPECT_TRUE(o.solved);
  EXPECT_TRUE(o.hold);
  EXPECT_EQ(o.reason, Value(HoldReason::kUnreachable));
  EXPECT_EQ((*o.command)[0], 6.0);
}

}  // namespace
}  // namespace hfv::ik
