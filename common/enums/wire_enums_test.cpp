#include "enums/wire_enums.hpp"

#include <gtest/gtest.h>
#include <hfv/msg/hfv.h>

#include <string>

namespace hfv::enums {
namespace {

TEST(WireEnums, ValuesEqualTheIdlConstants) {
  EXPECT_EQ(Value(ClockMode::kLockstep), msg::CLOCK_MODE_LOCKSTEP);
  EXPECT_EQ(Value(ClockMode::kRealtime), msg::CLOCK_MODE_REALTIME);

  EXPECT_EQ(Value(ImageEncoding::kRgb8), msg::ENCODING_RGB8);
  EXPECT_EQ(Value(ImageEncoding::kBgr8), msg::ENCODING_BGR8);
  EXPECT_EQ(Value(ImageEncoding::kMono8), msg::ENCODING_MONO8);

  EXPECT_EQ(Value(DepthSource::kTruth), msg::DEPTH_TRUTH);
  EXPECT_EQ(Value(DepthSource::kDesired), msg::DEPTH_DESIRED);
  EXPECT_EQ(Value(DepthSource::kPnp), msg::DEPTH_PNP);
  EXPECT_EQ(Value(DepthSource::kMean), msg::DEPTH_MEAN);

  EXPECT_EQ(Value(ControlMode::kHome), msg::MODE_HOME);
  EXPECT_EQ(Value(ControlMode::kServo), msg::MODE_SERVO);
  EXPECT_EQ(Value(ControlMode::kHold), msg::MODE_HOLD);
  EXPECT_EQ(Value(ControlMode::kRetract), msg::MODE_RETRACT);

  EXPECT_EQ(Value(HoldReason::kNone), msg::HOLD_NONE);
  EXPECT_EQ(Value(HoldReason::kDirective), msg::HOLD_DIRECTIVE);
  EXPECT_EQ(Value(HoldReason::kStaleInput), msg::HOLD_STALE_INPUT);
  EXPECT_EQ(Value(HoldReason::kInvalidInput), msg::HOLD_INVALID_INPUT);
  EXPECT_EQ(Value(HoldReason::kForceUnhealthy), msg::HOLD_FORCE_UNHEALTHY);
  EXPECT_EQ(Value(HoldReason::kFeaturesInvalid), msg::HOLD_FEATURES_INVALID);
  EXPECT_EQ(Value(HoldReason::kForceLimit), msg::HOLD_FORCE_LIMIT);
  EXPECT_EQ(Value(HoldReason::kUnreachable), msg::HOLD_UNREACHABLE);
  EXPECT_EQ(Value(HoldReason::kNotConverged), msg::HOLD_NOT_CONVERGED);
  EXPECT_EQ(Value(HoldReason::kStartup), msg::HOLD_STARTUP);
  EXPECT_EQ(Value(HoldReason::kServiceMissing), msg::HOLD_SERVICE_MISSING);
  EXPECT_EQ(Value(HoldReason::kOperator), msg::HOLD_OPERATOR);
  EXPECT_EQ(Value(HoldReason::kConfigMismatch), msg::HOLD_CONFIG_MISMATCH);
  EXPECT_EQ(Value(HoldReason::kForeignWriter), msg::HOLD_FOREIGN_WRITER);

  EXPECT_EQ(Value(TaskPhase::kInit), msg::PHASE_INIT);
  EXPECT_EQ(Value(TaskPhase::kHome), msg::PHASE_HOME);
  EXPECT_EQ(Value(TaskPhase::kSelect), msg::PHASE_SELECT);
  EXPECT_EQ(Value(TaskPhase::kServo), msg::PHASE_SERVO);
  EXPECT_EQ(Value(TaskPhase::kContactDwell), msg::PHASE_CONTACT_DWELL);
  EXPECT_EQ(Value(TaskPhase::kStitch), msg::PHASE_STITCH);
  EXPECT_EQ(Value(TaskPhase::kRetract), msg::PHASE_RETRACT);
  EXPECT_EQ(Value(TaskPhase::kDone), msg::PHASE_DONE);
  EXPECT_EQ(Value(TaskPhase::kHold), msg::PHASE_HOLD);
  EXPECT_EQ(Value(TaskPhase::kFault), msg::PHASE_FAULT);

  EXPECT_EQ(Value(SpotStatus::kPending), msg::SPOT_PENDING);
  EXPECT_EQ(Value(SpotStatus::kTarget), msg::SPOT_TARGET);
  EXPECT_EQ(Value(SpotStatus::kDone), msg::SPOT_DONE);
  EXPECT_EQ(Value(SpotStatus::kFailed), msg::SPOT_FAILED);

  EXPECT_EQ(Value(SimHoldCause::kNone), msg::SIM_HOLD_NONE);
  EXPECT_EQ(Value(SimHoldCause::kWatchdog), msg::SIM_HOLD_WATCHDOG);
  EXPECT_EQ(Value(SimHoldCause::kLockstepTimeout), msg::SIM_HOLD_LOCKSTEP_TIMEOUT);
  EXPECT_EQ(Value(SimHoldCause::kRequested), msg::SIM_HOLD_REQUESTED);
  EXPECT_EQ(Value(SimHoldCause::kForeignCommander), msg::SIM_HOLD_FOREIGN_COMMANDER);

  EXPECT_EQ(Value(ServiceState::kStarting), msg::SERVICE_STARTING);
  EXPECT_EQ(Value(ServiceState::kActive), msg::SERVICE_ACTIVE);
  EXPECT_EQ(Value(ServiceState::kHold), msg::SERVICE_HOLD);
  EXPECT_EQ(Value(ServiceState::kFault), msg::SERVICE_FAULT);
  EXPECT_EQ(Value(ServiceState::kStopping), msg::SERVICE_STOPPING);

  EXPECT_EQ(Value(OperatorAction::kPause), msg::OPERATOR_PAUSE);
  EXPECT_EQ(Value(OperatorAction::kResume), msg::OPERATOR_RESUME);
  EXPECT_EQ(Value(OperatorAction::kSkipSpot), msg::OPERATOR_SKIP_SPOT);
  EXPECT_EQ(Value(OperatorAction::kAbort), msg::OPERATOR_ABORT);
  EXPECT_EQ(Value(OperatorAction::kClearCommander), msg::OPERATOR_CLEAR_COMMANDER);
}

// The printed names are parsed by tests and tools: every defined value has its own, the next one has none.
TEST(WireEnums, NamesAsPrinted) {
  EXPECT_STREQ(ControlModeName(msg::MODE_HOME), "HOME");
  EXPECT_STREQ(ControlModeName(msg::MODE_RETRACT), "RETRACT");
  EXPECT_STREQ(ControlModeName(msg::MODE_RETRACT + 1), "?");

  EXPECT_STREQ(HoldReasonName(msg::HOLD_NONE), "none");
  EXPECT_STREQ(HoldReasonName(msg::HOLD_STALE_INPUT), "stale input");
  EXPECT_STREQ(HoldReasonName(msg::HOLD_SERVICE_MISSING), "service missing");
  EXPECT_STREQ(HoldReasonName(msg::HOLD_FOREIGN_WRITER), "foreign writer");
  EXPECT_STREQ(HoldReasonName(msg::HOLD_FOREIGN_WRITER + 1), "?");

  EXPECT_STREQ(TaskPhaseName(msg::PHASE_INIT), "INIT");
  EXPECT_STREQ(TaskPhaseName(msg::PHASE_CONTACT_DWELL), "CONTACT_DWELL");
  EXPECT_STREQ(TaskPhaseName(TaskPhase::kFault), "FAULT");
  EXPECT_STREQ(TaskPhaseName(msg::PHASE_FAULT + 1), "?");

  EXPECT_STREQ(SpotStatusName(msg::SPOT_PENDING), "pending");
  EXPECT_STREQ(SpotStatusName(msg::SPOT_FAILED), "failed");
  EXPECT_STREQ(SpotStatusName(msg::SPOT_FAILED + 1), "?");

  EXPECT_STREQ(ServiceStateName(msg::SERVICE_STARTING), "STARTING");
  EXPECT_STREQ(ServiceStateName(msg::SERVICE_STOPPING), "STOPPING");
  EXPECT_STREQ(ServiceStateName(msg::SERVICE_STOPPING + 1), "?");

  for (std::uint32_t v = 0; v <= msg::HOLD_FOREIGN_WRITER; ++v) EXPECT_STRNE(HoldReasonName(v), "?") << v;
  for (std::uint32_t v = 0; v <= msg::PHASE_FAULT; ++v) EXPECT_STRNE(TaskPhaseName(v), "?") << v;
}

}  // namespace
}  // namespace hfv::enums
