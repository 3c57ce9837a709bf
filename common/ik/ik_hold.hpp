// The safety core of hfv-ik (docs/METHOD.md §Safety), without DDS: whether a tick's target is solved, whether the
// tick holds and why, and the joints a hold latches.
//
// Per tick, the first reason that applies, in this order:
//   the inputs' staleness reason (realtime)      (given)
//   non-finite measured joints                   HOLD_INVALID_INPUT
//   a second writer's target or directive        HOLD_FOREIGN_WRITER
//   the rejoin hold                              HOLD_STARTUP: an ik whose first tick is > 0 joined a running
//                                                loop (a restart) and holds for its first rejoin_hold_ticks ticks
//   a target marked invalid                      HOLD_DIRECTIVE (the controller holds)
//   a non-finite target                          HOLD_INVALID_INPUT
//   the solve (only when none of the above):     invalid input HOLD_INVALID_INPUT; CONVERGE mode also unreachable
//                                                HOLD_UNREACHABLE, not converged and not displacement-capped
//                                                HOLD_NOT_CONVERGED (SINGLE_STEP's one step never converges)
// A hold latches, once when it begins (and on the first tick: a (re)started ik starts holding, never at the
// config's home joints), the measured joints if they are finite, else it keeps the last command; the command
// while holding is the latched vector. Not holding, the command is the solve's and becomes the latch.
// Hold reasons are the wire values (enums/wire_enums.hpp).
//
// Real-time safety: allocates nothing (JointVector is bounded), never throws.
#pragma once

#include <cstdint>

#include "enums/wire_enums.hpp"
#include "ik/ik.hpp"
#include "kinematics/dh_chain.hpp"

namespace hfv::ik {

/// One tick's facts for the hold decision.
struct IkHoldInput {
  std::uint64_t tick = 0;           ///< the tick served
  bool first_tick = false;          ///< the first tick this ik serves
  std::uint32_t stale_reason = 0;   ///< HoldReason of stale inputs (realtime), kNone (0) when fresh
  bool foreign_writer = false;      ///< a second writer's input is refused this tick
  bool target_valid = false;        ///< the target's valid flag
  bool target_finite = false;       ///< the target's position and quaternion are finite
  const kinematics::JointVector* q_measured = nullptr;  ///< the measured joints (required; may be non-finite)
  const kinematics::JointVector* q_solved = nullptr;    ///< where the solve writes its joints (required)
};

struct IkHoldOutcome {
  bool hold = false;
  std::uint32_t reason = 0;    ///< HoldReason (kNone when not holding)
  bool solved = false;         ///< the solve ran (its status is in `status`)
  IkStatus status;             ///< the solve's status; default when it did not run
  bool rejoined = false;       ///< this first tick joined a running loop: the rejoin hold begins (logged)
  const kinematics::JointVector* command = nullptr;  ///< the joints to command (the latch or the solve's)
};

class IkHold {
 public:
  /// `q_start`: the latch before the first tick (never commanded: the first tick latches); `rejoin_hold_ticks`:
  /// how long an ik that joins a running loop holds.
  IkHold(const kinematics::JointVector& q_start, std::uint64_t rejoin_hold_ticks)
      : q_hold_(q_start), rejoin_hold_ticks_(rejoin_hold_ticks) {}

  /// The hold reason of a solve's status (kNone: command its joints).
  static std::uint32_t SolveVerdict(const IkStatus& st, bool single_step);

  /// One tick. `solve()` (returning an IkStatus, its joints written to *in.q_solved) runs only when no input
  /// holds the tick; `single_step` as for SolveVerdict.
  template <class Solve>
  IkHoldOutcome Step(const IkHoldInput& in, bool single_step, Solve&& solve) {
    IkHoldOutcome o;
    o.reason = Admit(in, &o.rejoined);
    if (o.reason == kNone) {
      o.status = solve();
      o.solved = true;
      o.reason = SolveVerdict(o.status, single_step);
    }
    Latch(in, &o);
    return o;
  }

  bool holding() const { return holding_; }
  std::uint64_t holds() const { return holds_; }  ///< holds begun (the first tick's counts)
  std::uint64_t rejoin_hold_ticks() const { return rejoin_hold_ticks_; }
  std::uint64_t rejoin_ticks_left() const { return rejoin_left_; }
  const kinematics::JointVector& q_hold() const { return q_hold_; }

 private:
  static constexpr std::uint32_t kNone = enums::Value(enums::HoldReason::kNone);
  std::uint32_t Admit(const IkHoldInput& in, bool* rejoined);
  void Latch(const IkHoldInput& in, IkHoldOutcome* o);

  kinematics::JointVector q_hold_;
  std::uint64_t rejoin_hold_ticks_ = 0;
  std::uint64_t rejoin_left_ = 0;
  bool holding_ = true;  // a (re)started ik holds until its first solve
  std::uint64_t holds_ = 0;
};

}  // namespace hfv::ik
