// The enumerated values of the wire types (idl/hfv.idl's `const unsigned long` groups: fastddsgen 2.3 makes a
// struct with an enum member non-plain, so the IDL spells its enums as constants) and the names logs and tools
// print for them. Header-only and free of Fast DDS and of generated types, so that the pure libraries (supervisor,
// metrics) and the services share one definition; wire_enums_test checks every value against the generated
// header, so a change of the IDL that is not made here fails the tests.
//
// A message field holds the value as an unsigned 32-bit integer: Value() gives it for an enumerator, and each
// name function takes the field as received (any value; "?" for one the IDL does not define). The names are the
// ones logs, reports and the monitor print, and that tests and tools parse: they never change.
//
// Real-time safety: everything here is constexpr; nothing allocates, throws or blocks.
#pragma once

#include <cstddef>
#include <cstdint>

namespace hfv::enums {

/// ClockMode (Clock.mode, SimStatus.mode).
enum class ClockMode : std::uint32_t { kLockstep = 0, kRealtime = 1 };

/// ImageEncoding (CameraImage.encoding).
enum class ImageEncoding : std::uint32_t { kRgb8 = 0, kBgr8 = 1, kMono8 = 2 };

/// DepthSource (Features.depth_source): where the features' depths come from.
enum class DepthSource : std::uint32_t { kTruth = 0, kDesired = 1, kPnp = 2, kMean = 3 };

/// ControlMode (ControlStatus.mode, Directive.mode).
enum class ControlMode : std::uint32_t { kHome = 0, kServo = 1, kHold = 2, kRetract = 3 };

/// HoldReason (ControlStatus, IkStatus and Heartbeat hold_reason): why a service holds.
enum class HoldReason : std::uint32_t {
  kNone = 0,
  kDirective = 1,        ///< asked to hold
  kStaleInput = 2,       ///< an input missed its deadline
  kInvalidInput = 3,     ///< non-finite or invalid input
  kForceUnhealthy = 4,
  kFeaturesInvalid = 5,
  kForceLimit = 6,
  kUnreachable = 7,
  kNotConverged = 8,
  kStartup = 9,          ///< a (re)started service before its first consistent inputs
  kServiceMissing = 10,  ///< supervisor: a critical service's heartbeat is missing (or FAULT)
  kOperator = 11,        ///< paused by the operator (hfv/operator)
  kConfigMismatch = 12,  ///< supervisor: a critical service runs another config
  kForeignWriter = 13,   ///< controller, ik: an input from a second writer (refused)
};

/// TaskPhase (TaskState.phase): the supervisor's task phase.
enum class TaskPhase : std::uint32_t {
  kInit = 0,
  kHome = 1,
  kSelect = 2,
  kServo = 3,
  kContactDwell = 4,
  kStitch = 5,
  kRetract = 6,
  kDone = 7,
  kHold = 8,
  kFault = 9,
};

/// SpotStatus (TaskState.spots, LandmarkColours.spots): a spot's state and its landmarks' colour.
enum class SpotStatus : std::uint32_t { kPending = 0, kTarget = 1, kDone = 2, kFailed = 3 };

/// SimStatus.hold_cause: why the sim holds the arm.
enum class SimHoldCause : std::uint32_t {
  kNone = 0,
  kWatchdog = 1,          ///< no usable joint command for sim.watchdog_s (sim time)
  kLockstepTimeout = 2,   ///< lockstep: a tick's command did not arrive within the wall timeout
  kRequested = 3,         ///< the command asked for a hold (JointCommand.hold)
  kForeignCommander = 4,  ///< a command from a writer other than the latched commander
};

/// ServiceState (Heartbeat.state).
enum class ServiceState : std::uint32_t { kStarting = 0, kActive = 1, kHold = 2, kFault = 3, kStopping = 4 };

/// OperatorAction (OperatorCommand.action); 0 is no action.
enum class OperatorAction : std::uint32_t {
  kPause = 1,
  kResume = 2,
  kSkipSpot = 3,
  kAbort = 4,
  kClearCommander = 5,
};

/// The wire value of an enumerator (the message field's value).
template <typename Enum>
constexpr std::uint32_t Value(Enum e) {
  return static_cast<std::uint32_t>(e);
}

namespace detail {
template <std::size_t N>
constexpr const char* NameAt(const char* const (&names)[N], std::uint32_t value) {
  return value < N ? names[value] : "?";
}
inline constexpr const char* kControlModeNames[] = {"HOME", "SERVO", "HOLD", "RETRACT"};
inline constexpr const char* kHoldReasonNames[] = {
    "none",          "directive", "stale input",     "invalid input", "force unhealthy", "features invalid",
    "force limit",   "unreachable", "not converged", "startup",       "service missing", "operator",
    "config mismatch", "foreign writer"};
inline constexpr const char* kTaskPhaseNames[] = {"INIT",    "HOME", "SELECT", "SERVO", "CONTACT_DWELL",
                                                  "STITCH",  "RETRACT", "DONE", "HOLD",  "FAULT"};
inline constexpr const char* kSpotStatusNames[] = {"pending", "target", "done", "failed"};
inline constexpr const char* kServiceStateNames[] = {"STARTING", "ACTIVE", "HOLD", "FAULT", "STOPPING"};
static_assert(sizeof(kHoldReasonNames) / sizeof(kHoldReasonNames[0]) == Value(HoldReason::kForeignWriter) + 1);
static_assert(sizeof(kTaskPhaseNames) / sizeof(kTaskPhaseNames[0]) == Value(TaskPhase::kFault) + 1);
static_assert(sizeof(kServiceStateNames) / sizeof(kServiceStateNames[0]) == Value(ServiceState::kStopping) + 1);
}  // namespace detail

/// "HOME", "SERVO", "HOLD", "RETRACT"; "?" for any other value.
constexpr const char* ControlModeName(std::uint32_t mode) { return detail::NameAt(detail::kControlModeNames, mode); }

/// A hold reason for logs, lower case: "none", "stale input", "service missing", ...; "?" for any other value.
constexpr const char* HoldReasonName(std::uint32_t reason) {
  return detail::NameAt(detail::kHoldReasonNames, reason);
}

/// "INIT", "HOME", "SELECT", "SERVO", "CONTACT_DWELL", "STITCH", "RETRACT", "DONE", "HOLD", "FAULT"; "?" else.
constexpr const char* TaskPhaseName(std::uint32_t phase) { return detail::NameAt(detail::kTaskPhaseNames, phase); }
constexpr const char* TaskPhaseName(TaskPhase phase) { return TaskPhaseName(Value(phase)); }

/// "pending", "target", "done", "failed"; "?" for any other value.
constexpr const char* SpotStatusName(std::uint32_t status) {
  return detail::NameAt(detail::kSpotStatusNames, status);
}

/// "STARTING", "ACTIVE", "HOLD", "FAULT", "STOPPING"; "?" for any other value.
constexpr const char* ServiceStateName(std::uint32_t state) {
  return detail::NameAt(detail::kServiceStateNames, state);
}

}  // namespace hfv::enums
