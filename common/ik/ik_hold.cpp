#include "ik/ik_hold.hpp"

namespace hfv::ik {
namespace {

using enums::HoldReason;
using enums::Value;

}  // namespace

std::uint32_t IkHold::SolveVerdict(const IkStatus& st, bool single_step) {
  if (st.reason == IkReason::kInvalidInput) return Value(HoldReason::kInvalidInput);
  if (single_step) return kNone;  // the report's one step never converges in a tick by design: it is the command
  if (st.reason == IkReason::kUnreachable) return Value(HoldReason::kUnreachable);
  if (!st.converged && !st.displacement_capped) return Value(HoldReason::kNotConverged);
  return kNone;
}

std::uint32_t IkHold::Admit(const IkHoldInput& in, bool* rejoined) {
  *rejoined = in.first_tick && in.tick > 0;
  if (*rejoined) rejoin_left_ = rejoin_hold_ticks_;  // joined a running loop: re-enter through a hold
  std::uint32_t reason = in.stale_reason;
  if (reason == kNone && !in.q_measured->allFinite()) reason = Value(HoldReason::kInvalidInput);
  if (reason == kNone && in.foreign_writer) reason = Value(HoldReason::kForeignWriter);
  if (reason == kNone && rejoin_left_ > 0) reason = Value(HoldReason::kStartup);
  if (rejoin_left_ > 0) rejoin_left_--;
  if (reason == kNone && !in.target_valid) reason = Value(HoldReason::kDirective);
  if (reason == kNone && !in.target_finite) reason = Value(HoldReason::kInvalidInput);
  return reason;
}

void IkHold::Latch(const IkHoldInput& in, IkHoldOutcome* o) {
  o->hold = o->reason != kNone;
  if (o->hold && (!holding_ || in.first_tick)) {
    // Latch once, when the hold begins: the measured joints if they are usable, else the last command.
    if (in.q_measured->allFinite()) q_hold_ = *in.q_measured;
    holds_++;
  }
  holding_ = o->hold;
  if (!o->hold) q_hold_ = *in.q_solved;
  o->command = &q_hold_;
}

}  // namespace hfv::ik
