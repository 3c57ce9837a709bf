// hfv-supervisor's task state machine (docs/METHOD.md: the steps of §Task, the rules of §Safety); no DDS, no files.
//
//   INIT -> HOME -> SELECT spot -> SERVO -> CONTACT_DWELL -> STITCH -> RETRACT -> HOME -> ... -> DONE
//   plus HOLD (inputs missing / unhealthy, the controller holding for its own reason, start-up, resume check)
//   and FAULT (home or retract not reached in time, a hold longer than hold_fault_s, the journal failing).
//
// One Step per control tick, from the controller's status of the previous tick; every time is the sim time
// given in the input, so a lockstep run is deterministic. Each Step leaves the journal records of what it
// decided in Events(); the caller must make them durable before it publishes the output (Sequencer does):
// the "stitching i" record reaches the disk before the jaw-close directive leaves the process.
//
// With f_d = 0 (the parity profile) SERVO ends once the image converged and the dwell judges only the servo
// error, the report's mode-1 exit.
// Spot attempt: SERVO until the status says in contact (time to contact), then CONTACT_DWELL: samples with
// force within f_d (1 +- sample_band) and servo error under its threshold accumulate a window; a sample outside
// restarts it; a window of dwell_s whose mean |f - f_d| is within force_band f_d passes. STITCH: jaw closed
// for jaw_phase_s, then open for jaw_phase_s ("stitching i" at its start, "stitched i" with the metrics at its
// end; the spot turns green then). An abort (force above f_max, or predicted above it within
// force_guard_lookahead_s from the force rate; servo + dwell longer than servo_timeout_s, hold time excluded)
// retracts, then retries the spot or, after more than max_retries aborts, marks it failed.
//
// Resume rule (the machine starts from the Progress replayed from the journal): a restart holds first
// (resume_hold_s of healthy inputs); a spot with "stitching" but no "stitched" is then re-checked: held still,
// contact must be reported throughout, then servoed with the dwell criteria for up to resume_check_timeout_s;
// if it passes, "stitched i" is written without a second jaw cycle, else the attempt is aborted
// (RESUME_CHECK_FAILED) and the spot retried. Otherwise the tool retracts if it may be at the skin, goes home,
// and continues at the lowest pending spot: never a spot stitched twice, never one skipped. A hold inside
// STITCH ends in the same re-check. A hold inside SERVO or CONTACT_DWELL ends the attempt (HOLD_INTERRUPTED,
// counted as an abort): retract, home, and a new approach, never a continued one.
//
// Real-time safety: Step allocates only when it emits records (a few per spot), never in a steady phase.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "enums/wire_enums.hpp"
#include "hfv/journal/journal.pb.h"
#include "supervisor/progress.hpp"

namespace hfv::supervisor {

// The wire enums of the directive and the task state (enums/wire_enums.hpp, the values of idl/hfv.idl).
using Mode = enums::ControlMode;
using Phase = enums::TaskPhase;
using SpotColour = enums::SpotStatus;
inline constexpr uint32_t kHoldNone = enums::Value(enums::HoldReason::kNone);
inline constexpr uint32_t kHoldDirective = enums::Value(enums::HoldReason::kDirective);
inline constexpr uint32_t kHoldStaleInput = enums::Value(enums::HoldReason::kStaleInput);
inline constexpr uint32_t kHoldInvalidInput = enums::Value(enums::HoldReason::kInvalidInput);
inline constexpr uint32_t kHoldStartup = enums::Value(enums::HoldReason::kStartup);
inline constexpr uint32_t kHoldOperator = enums::Value(enums::HoldReason::kOperator);  ///< paused by the operator

/// An operator's request (hfv/operator): its OperatorAction (journal.proto; 0 = none), its id and sender. One per
/// Step, journalled first as an OperatorCommand record, then applied or refused. PAUSE holds the task as an input
/// loss does (same resume rules; an approach interrupted by a pause is aborted with OPERATOR_PAUSE, which does not
/// count against max_retries), with no hold_fault_s timeout while paused; RESUME ends the pause; SKIP_SPOT fails
/// the current spot (or, between attempts, the next pending one) with OPERATOR_SKIP and retracts, refused while a
/// stitch is in progress or unconfirmed; ABORT ends the run in FAULT.
struct OperatorRequest {
  uint32_t action = 0;
  uint64_t request_id = 0;
  const char* origin = "";
};

struct Params {
  int spot_count = 5;
  double f_d_n = 0.5;
  double f_max_n = 3.0;
  /// The dwell passes when the mean |f - f_d| of the filtered force over the window is within this fraction of
  /// f_d: docs/METHOD.md §Bar's figure on the sensor's view, with margin (the bar, 5 %, is judged on the true force).
  double force_band_fraction = 0.04;
  /// Every dwell sample within f_d (1 +- this): about 5 sigma of the filtered force noise, so that a window starts
  /// only once the force has settled, not on its rise.
  double sample_band_fraction = 0.10;
  double dwell_s = 2.0;
  double servo_timeout_s = 60.0;             ///< SERVO + CONTACT_DWELL per attempt, hold time excluded
  double home_timeout_s = 20.0;              ///< HOME, and RETRACT, each
  uint32_t max_retries = 1;
  double servo_error_threshold_px = 0.3;
  double force_guard_lookahead_s = 0.05;
  double jaw_rest_rad = 0.0;                 ///< outside STITCH
  double jaw_closed_rad = -0.349;            ///< first half of STITCH
  double jaw_open_rad = 0.5;                 ///< second half of STITCH
  double jaw_phase_s = 0.5;                  ///< each half
  double resume_hold_s = 0.5;                ///< healthy inputs needed to leave a hold (start, restart, input loss)
  double hold_fault_s = 60.0;                ///< a hold longer than this is a FAULT
  double resume_check_timeout_s = 4.0;       ///< resume check after the hold (default dwell_s + 2 s)
  std::string config_name;
};

/// The controller's status of the previous tick (ControlStatus), as the machine needs it.
struct StatusSample {
  bool present = false;  ///< received for the expected tick (lockstep) or fresh (realtime), and finite
  Mode mode = Mode::kHold;
  int32_t target_spot = -1;
  double servo_error_px = 0.0;
  double force_n = 0.0;
  bool in_contact = false;
  bool converged = false;
  bool holding = false;
  uint32_t hold_reason = kHoldNone;
};

struct StepInput {
  int64_t sim_time_ns = 0;
  StatusSample status;
  bool inputs_healthy = true;      ///< other inputs (force health, realtime freshness); false: HOLD
  uint32_t unhealthy_reason = 0;   ///< HoldReason when !inputs_healthy
  OperatorRequest request;         ///< applied before the tick's rules (journalled: an OperatorCommand record)
};

struct StepOutput {
  // Directive
  Mode mode = Mode::kHold;
  int32_t target_spot = -1;
  double jaw_rad = 0.0;
  // Task state / landmark colours
  Phase phase = Phase::kInit;
  int32_t current_spot = -1;
  int spot_count = 0;
  std::array<SpotColour, kMaxSpots> colours{};
  std::array<uint32_t, kMaxSpots> attempts{};
  int done_count = 0;
  int failed_count = 0;
  uint32_t hold_reason = kHoldNone;  ///< why the machine holds (heartbeat), kHoldNone otherwise
};

class TaskMachine {
 public:
  /// `restored`: Replay of the journal (a default Progress for a fresh run). Precondition: params validated.
  TaskMachine(Params params, Progress restored);

  /// Why the machine is in FAULT (empty otherwise).
  const std::string& fault_reason() const { return fault_reason_; }

  /// One tick. Clears and refills Events(). Time must not go backwards.
  void Step(const StepInput& in, StepOutput* out);

  /// Records decided by the last Step, in order; already applied to progress().
  std::vector<journal::Record>& Events() { return events_; }

  /// Enters FAULT from outside (e.g. the journal cannot be written): Events() then holds only the Fault record.
  void Fault(const std::string& reason, int64_t sim_time_ns);

  /// The output of the current state, without stepping.
  void Output(StepOutput* out) { Fill(out); }

  Phase phase() const;
  /// Paused by the operator (OPERATOR_PAUSE until OPERATOR_RESUME): the machine holds, with no hold timeout.
  bool paused() const { return paused_; }
  const Progress& progress() const { return progress_; }
  const Params& params() const { return params_; }

 private:
  enum class Stage {
    kInit, kStartupHold, kHome, kSelect, kServo, kDwell, kStitchClose, kStitchOpen, kRetract, kDone, kHold,
    kVerifyHold, kVerifyDwell, kFault
  };
  struct Window {
    int n = 0;
    int64_t first_ns = 0;
    double sum = 0, abs_error_sum = 0, min = 0, max = 0, last_error_px = 0;
    void Reset() { n = 0; }
  };

  /// What every stage handler of one Step reads: the status, its time [ns], the time since the last Step [s],
  /// whether the inputs are usable and, if not, why (a HoldReason).
  struct Tick {
    const StatusSample& s;
    int64_t t;
    double dt;
    bool ok;
    uint32_t reason;
  };

  void Enter(Stage s, int64_t t);
  /// Appends the record of time t to Events(), `fill(journal::Record*)` setting its event, and applies it to
  /// progress(): every journal record of the machine is made here.
  template <typename FillRecord>
  void Journal(int64_t t, FillRecord fill);
  /// Inputs unusable in a motion stage: enters HOLD, to resume the stage (or the re-check) afterwards.
  void HoldMotion(uint32_t reason, int64_t t);
  /// The inputs have been usable since ok_since_ns_ (set to t if unset) for resume_hold_s.
  bool HealthyLongEnough(int64_t t);
  /// Journals "stitched" with the metrics, ends the attempt and retracts.
  void Stitched(int64_t t);
  // One handler per stage, called by Step once the force guard and the hold rule have been applied.
  void StepInit(int64_t t);
  void StepHold(const Tick& k);  // kStartupHold, kHold
  void StepHome(const Tick& k);
  void StepSelect(int64_t t);
  void StepServo(const Tick& k);
  void StepDwell(const Tick& k);
  void StepStitchClose(const Tick& k);
  void StepStitchOpen(const Tick& k);
  void StepVerifyHold(const Tick& k);
  void StepVerifyDwell(const Tick& k);
  void StepRetract(const Tick& k);
  void Abort(journal::AbortReason reason, double force_n, int64_t t);
  bool InputsOk(const StepInput& in, uint32_t* reason) const;
  bool Answers(const StatusSample& s, Mode mode) const;
  bool ForceGuard(const StatusSample& s, int64_t t);
  // Adds a dwell sample; true when the window passed (metrics filled).
  bool DwellSample(const StatusSample& s, int64_t t);
  void EnterFault(const std::string& reason, int64_t t);
  /// Applies an operator's request: journals it (applied or refused, with a note), then acts.
  void Operate(const OperatorRequest& request, int64_t t);
  void Fill(StepOutput* out);

  Params params_;
  Progress progress_;
  std::vector<journal::Record> events_;
  Stage stage_ = Stage::kInit;
  Stage resume_stage_ = Stage::kHome;  // after kStartupHold / kHold
  bool resumed_run_ = false;
  int64_t stage_start_ns_ = 0;
  int64_t last_ns_ = 0;
  bool have_last_ = false;
  int64_t ok_since_ns_ = -1;  // holds: healthy inputs since
  int64_t hold_since_ns_ = 0;
  uint32_t hold_reason_ = kHoldNone;
  int spot_ = -1;
  bool attempt_active_ = false;
  double attempt_active_s_ = 0;   // SERVO + DWELL time of this attempt, holds excluded
  double stage_active_s_ = 0;     // time in HOME / RETRACT, holds excluded
  bool prev_force_valid_ = false;
  double prev_force_n_ = 0;
  int64_t prev_force_ns_ = 0;
  Window window_;
  journal::SpotMetrics metrics_;
  std::string fault_reason_;
  double jaw_rad_ = 0;  // last jaw command
  bool paused_ = false;             // the operator's pause
  bool operator_interrupted_ = false;  // the current hold interrupted a motion stage because of the pause
};

}  // namespace hfv::supervisor
