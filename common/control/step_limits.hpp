// Per-tick step limits shared by the control laws, and the status the laws return.
//
// A step is a tool twist (v [m], w [rad]) at the tool tip in tool axes, applied as X_RT <- X_RT * exp(step).
// Real-time safe: no allocation, no throw.
#pragma once

#include "frames/frames.hpp"

namespace hfv::control {

/// Bounds on one tick's step. Plain struct (filled by the config library); see DefaultStepLimits().
struct StepLimits {
  double max_translation_m = 0.0;  // bound on |v| of the step [m per tick], > 0
  double max_rotation_rad = 0.0;   // bound on |w| of the step [rad per tick], > 0
};

/// 1 mm and 0.02 rad per 33 ms tick (30 mm/s, 0.6 rad/s): a tenth of the dVRK simulators' Cartesian caps
/// (0.2-0.4 m/s, 1-5 rad/s, docs/METHOD.md §Facts), well inside one converged IK solve (13 mm / 0.17 rad per tick), and
/// fast enough to servo a few-mm error in well under a second.
StepLimits DefaultStepLimits();

/// Throws std::invalid_argument naming `owner`.field, its value and the expected range.
void ValidateStepLimits(const StepLimits& limits, const char* owner);

/// Scales the whole step (direction preserved) so that |v| <= max_translation_m and |w| <= max_rotation_rad.
/// Returns the scale applied (1 when not saturated). Real-time safe.
double LimitStep(const StepLimits& limits, frames::Vec6* step);

/// Result of a law's per-tick step. On anything but kOk the law outputs its safe command: hold (the step is zero
/// and the new pose equals the current one) and its state is left unchanged.
enum class LawStatus {
  kOk,
  kBadInput,        // a non-finite value, a depth <= 0, or an invalid pose
  kIllConditioned,  // the interaction matrix (or its 4-column block) is rank deficient
};

/// Name of a status for logs ("ok", "bad_input", "ill_conditioned").
const char* ToString(LawStatus status);

}  // namespace hfv::control
