#include "supervisor/task_machine.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hfv::supervisor {

namespace {
double Seconds(int64_t ns) { return static_cast<double>(ns) * 1e-9; }
}  // namespace

TaskMachine::TaskMachine(Params params, Progress restored) : params_(std::move(params)), progress_(restored) {
  jaw_rad_ = params_.jaw_rest_rad;
  events_.reserve(8);
}

Phase TaskMachine::phase() const {
  switch (stage_) {
    case Stage::kInit: return Phase::kInit;
    case Stage::kStartupHold: return resumed_run_ ? Phase::kHold : Phase::kInit;
    case Stage::kHome: return Phase::kHome;
    case Stage::kSelect: return Phase::kSelect;
    case Stage::kServo: return Phase::kServo;
    case Stage::kDwell: return Phase::kContactDwell;
    case Stage::kStitchClose:
    case Stage::kStitchOpen: return Phase::kStitch;
    case Stage::kRetract: return Phase::kRetract;
    case Stage::kDone: return Phase::kDone;
    case Stage::kHold:
    case Stage::kVerifyHold:
    case Stage::kVerifyDwell: return Phase::kHold;
    case Stage::kFault: return Phase::kFault;
  }
  return Phase::kFault;
}

template <typename FillRecord>
void TaskMachine::Journal(int64_t t, FillRecord fill) {
  journal::Record& r = events_.emplace_back();
  r.set_sim_time_ns(t);
  fill(&r);
  Apply(progress_, r);
}

void TaskMachine::Enter(Stage s, int64_t t) {
  if (s == Stage::kHold || s == Stage::kStartupHold || s == Stage::kVerifyHold) {
    hold_since_ns_ = t;
    ok_since_ns_ = -1;
    prev_force_valid_ = false;
  }
  if (s == Stage::kDwell || s == Stage::kVerifyDwell) window_.Reset();
  stage_ = s;
  stage_start_ns_ = t;
  stage_active_s_ = 0;
}

void TaskMachine::EnterFault(const std::string& reason, int64_t t) {
  if (stage_ == Stage::kFault) return;
  fault_reason_ = reason;
  Journal(t, [&](journal::Record* r) { r->mutable_fault()->set_reason(reason); });
  attempt_active_ = false;
  Enter(Stage::kFault, t);
}

void TaskMachine::Fault(const std::string& reason, int64_t sim_time_ns) {
  events_.clear();
  EnterFault(reason, sim_time_ns);
}

void TaskMachine::Operate(const OperatorRequest& request, int64_t t) {
  const bool ended = stage_ == Stage::kDone || stage_ == Stage::kFault;
  const std::string where =
      std::string(" in ") + enums::TaskPhaseName(phase()) + (spot_ >= 0 ? " at spot " + std::to_string(spot_) : "");
  bool applied = false;
  std::string note;
  int target = -1;
  if (ended) {
    note = "refused: the run has ended";
  } else {
    switch (request.action) {
      case journal::PAUSE:
        applied = !paused_;
        note = applied ? "paused" + where : "refused: already paused";
        break;
      case journal::RESUME:
        applied = paused_;
        note = applied ? "resumed" + where : "refused: not paused";
        break;
      case journal::SKIP_SPOT: {
        target = attempt_active_ && spot_ >= 0 ? spot_ : progress_.NextPendingSpot();
        const bool stitching = stage_ == Stage::kStitchClose || stage_ == Stage::kStitchOpen ||
                               stage_ == Stage::kVerifyHold || stage_ == Stage::kVerifyDwell ||
                               (target >= 0 && progress_.unconfirmed_stitch == target);
        if (target < 0) {
          note = "refused: no pending spot";
        } else if (stitching) {
          note = "refused: the stitch of spot " + std::to_string(target) + " is in progress";
        } else {
          applied = true;
          note = "skipped spot " + std::to_string(target) + where;
        }
        break;
      }
      case journal::ABORT:
        applied = true;
        note = "aborted" + where;
        break;
      default:
        note = "refused: unknown action " + std::to_string(request.action);
        break;
    }
  }
  Journal(t, [&](journal::Record* r) {
    auto* op = r->mutable_operator_command();
    op->set_action(journal::OperatorAction_IsValid(static_cast<int>(request.action))
                       ? static_cast<journal::OperatorAction>(request.action)
                       : journal::OPERATOR_ACTION_UNSPECIFIED);
    op->set_request_id(request.request_id);
    op->set_origin(request.origin == nullptr ? "" : request.origin);
    op->set_applied(applied);
    op->set_note(note);
    op->set_spot(target >= 0 ? target : spot_);
  });
  if (!applied) return;
  switch (request.action) {
    case journal::PAUSE:
      paused_ = true;
      break;
    case journal::RESUME:
      paused_ = false;
      hold_since_ns_ = t;  // the hold timeout counts from the end of the pause
      ok_since_ns_ = -1;
      break;
    case journal::SKIP_SPOT: {
      const bool active = attempt_active_ && target == spot_;
      Journal(t, [&](journal::Record* r) {
        auto* failed = r->mutable_spot_failed();
        failed->set_spot(static_cast<uint32_t>(target));
        failed->set_reason(journal::OPERATOR_SKIP);
        if (active) *failed->mutable_metrics() = metrics_;
      });
      if (active) {
        attempt_active_ = false;
        // The tool may be at the skin: retract (after the hold, if the task is held).
        if (stage_ == Stage::kHold) {
          resume_stage_ = Stage::kRetract;
        } else {
          Enter(Stage::kRetract, t);
        }
      }
      break;
    }
    case journal::ABORT:
      paused_ = false;
      EnterFault(std::string("aborted by the operator") + (request.origin && *request.origin ? std::string(" (") + request.origin + ")" : ""), t);
      break;
    default:
      break;
  }
}

void TaskMachine::Abort(journal::AbortReason reason, double force_n, int64_t t) {
  Journal(t, [&](journal::Record* r) {
    auto* aborted = r->mutable_spot_aborted();
    aborted->set_spot(static_cast<uint32_t>(spot_));
    aborted->set_reason(reason);
    aborted->set_force_n(force_n);
    aborted->set_attempt(progress_.spots[spot_].attempts);
  });
  if (progress_.spots[spot_].aborts > params_.max_retries) {
    Journal(t, [&](journal::Record* r) {
      auto* failed = r->mutable_spot_failed();
      failed->set_spot(static_cast<uint32_t>(spot_));
      failed->set_reason(journal::RETRIES_EXHAUSTED);
      *failed->mutable_metrics() = metrics_;
    });
  }
  attempt_active_ = false;
  Enter(Stage::kRetract, t);
}

bool TaskMachine::InputsOk(const StepInput& in, uint32_t* reason) const {
  const StatusSample& s = in.status;
  // The caller's reason first: it names the root cause (e.g. a service missing) that a stale status follows from.
  if (!in.inputs_healthy) {
    *reason = in.unhealthy_reason;
    return false;
  }
  if (!s.present) {
    *reason = kHoldStaleInput;
    return false;
  }
  if (!std::isfinite(s.force_n) || !std::isfinite(s.servo_error_px)) {
    *reason = kHoldInvalidInput;
    return false;
  }
  if (s.holding && s.hold_reason != kHoldDirective) {
    *reason = s.hold_reason == kHoldNone ? kHoldStartup : s.hold_reason;
    return false;
  }
  *reason = kHoldNone;
  return true;
}

bool TaskMachine::Answers(const StatusSample& s, Mode mode) const {
  return s.present && !s.holding && s.mode == mode && (mode != Mode::kServo || s.target_spot == spot_);
}

bool TaskMachine::ForceGuard(const StatusSample& s, int64_t t) {
  const double f = s.force_n;
  if (!std::isfinite(f)) return false;
  metrics_.set_peak_force_n(std::max(metrics_.peak_force_n(), f));
  journal::AbortReason reason = journal::ABORT_REASON_UNSPECIFIED;
  if (f > params_.f_max_n) {
    reason = journal::FORCE_LIMIT;
  } else if (prev_force_valid_ && t > prev_force_ns_) {
    const double rate = (f - prev_force_n_) / Seconds(t - prev_force_ns_);
    if (rate > 0 && f + rate * params_.force_guard_lookahead_s > params_.f_max_n) reason = journal::FORCE_PREDICTED;
  }
  prev_force_valid_ = true;
  prev_force_n_ = f;
  prev_force_ns_ = t;
  if (reason == journal::ABORT_REASON_UNSPECIFIED) return false;
  Abort(reason, f, t);
  return true;
}

bool TaskMachine::DwellSample(const StatusSample& s, int64_t t) {
  const double f = s.force_n;
  // f_d = 0 (the parity profile): the report's mode-1 exit, image converged, with no force criterion.
  const bool force_task = params_.f_d_n > 0;
  const bool ok = (!force_task || (s.in_contact && std::abs(f - params_.f_d_n) <=
                                                       params_.sample_band_fraction * params_.f_d_n)) &&
                  s.servo_error_px <= params_.servo_error_threshold_px;
  if (!ok) {
    window_.Reset();
    return false;
  }
  if (window_.n == 0) {
    window_.first_ns = t;
    window_.sum = 0;
    window_.abs_error_sum = 0;
    window_.min = f;
    window_.max = f;
  }
  window_.n++;
  window_.sum += f;
  window_.abs_error_sum += std::abs(f - params_.f_d_n);
  window_.min = std::min(window_.min, f);
  window_.max = std::max(window_.max, f);
  window_.last_error_px = s.servo_error_px;
  const double length_s = Seconds(t - window_.first_ns);
  if (length_s + 1e-9 < params_.dwell_s) return false;
  const double mean = window_.sum / window_.n;
  const double mean_abs_error = window_.abs_error_sum / window_.n;
  if (force_task && mean_abs_error > params_.force_band_fraction * params_.f_d_n) {
    window_.Reset();
    return false;
  }
  metrics_.set_dwell_mean_force_n(mean);
  metrics_.set_dwell_min_force_n(window_.min);
  metrics_.set_dwell_max_force_n(window_.max);
  metrics_.set_dwell_s(length_s);
  metrics_.set_servo_error_px(window_.last_error_px);
  return true;
}

void TaskMachine::Step(const StepInput& in, StepOutput* out) {
  events_.clear();
  const int64_t t = in.sim_time_ns;
  const double dt = have_last_ ? std::max(0.0, Seconds(t - last_ns_)) : 0.0;
  last_ns_ = t;
  have_last_ = true;
  const StatusSample& s = in.status;
  if (in.request.action != 0) Operate(in.request, t);
  uint32_t reason = kHoldNone;
  bool ok = InputsOk(in, &reason);
  if (paused_) {
    ok = false;
    reason = kHoldOperator;
  }

  // The force guard acts in every stage of an attempt, holds included.
  const bool aborted = attempt_active_ && s.present && ForceGuard(s, t);
  if (!aborted) {
    if (!ok) HoldMotion(reason, t);
    const Tick tick{s, t, dt, ok, reason};
    switch (stage_) {
      case Stage::kInit: StepInit(t); break;
      case Stage::kStartupHold:
      case Stage::kHold: StepHold(tick); break;
      case Stage::kHome: StepHome(tick); break;
      case Stage::kSelect: StepSelect(t); break;
      case Stage::kServo: StepServo(tick); break;
      case Stage::kDwell: StepDwell(tick); break;
      case Stage::kStitchClose: StepStitchClose(tick); break;
      case Stage::kStitchOpen: StepStitchOpen(tick); break;
      case Stage::kVerifyHold: StepVerifyHold(tick); break;
      case Stage::kVerifyDwell: StepVerifyDwell(tick); break;
      case Stage::kRetract: StepRetract(tick); break;
      case Stage::kDone:
      case Stage::kFault: break;
    }
  }
  Fill(out);
}

void TaskMachine::HoldMotion(uint32_t reason, int64_t t) {
  Stage resume = stage_;
  switch (stage_) {
    case Stage::kServo:
    case Stage::kDwell: resume = Stage::kServo; break;
    case Stage::kStitchClose:
    case Stage::kStitchOpen:
    case Stage::kVerifyDwell: resume = Stage::kVerifyHold; break;
    case Stage::kHome:
    case Stage::kSelect:
    case Stage::kRetract: break;
    default: return;  // not a motion stage: its handler deals with the inputs
  }
  resume_stage_ = resume;
  hold_reason_ = reason;
  operator_interrupted_ = reason == kHoldOperator;
  Enter(Stage::kHold, t);
}

bool TaskMachine::HealthyLongEnough(int64_t t) {
  if (ok_since_ns_ < 0) ok_since_ns_ = t;
  return Seconds(t - ok_since_ns_) + 1e-9 >= params_.resume_hold_s;
}

void TaskMachine::Stitched(int64_t t) {
  Journal(t, [&](journal::Record* r) {
    r->mutable_stitched()->set_spot(static_cast<uint32_t>(spot_));
    *r->mutable_stitched()->mutable_metrics() = metrics_;
  });
  attempt_active_ = false;
  Enter(Stage::kRetract, t);
}

void TaskMachine::StepInit(int64_t t) {
  if (progress_.started) {
    resumed_run_ = true;
    Journal(t, [&](journal::Record* r) {
      auto* res = r->mutable_resumed();
      res->set_records_replayed(static_cast<uint32_t>(progress_.records));
      res->set_unconfirmed_stitch_spot(progress_.unconfirmed_stitch);
      res->set_next_spot(progress_.NextPendingSpot());
    });
    if (progress_.run_done) {
      Enter(Stage::kDone, t);
      return;
    }
    if (progress_.unconfirmed_stitch >= 0) {
      spot_ = progress_.unconfirmed_stitch;
      attempt_active_ = true;
      metrics_.Clear();
      metrics_.set_attempts(progress_.spots[spot_].attempts);
      hold_reason_ = kHoldStartup;
      Enter(Stage::kVerifyHold, t);
      return;
    }
    spot_ = progress_.last_spot;
    resume_stage_ = progress_.near_skin && spot_ >= 0 ? Stage::kRetract : Stage::kHome;
  } else {
    Journal(t, [&](journal::Record* r) {
      auto* rs = r->mutable_run_started();
      rs->set_spot_count(static_cast<uint32_t>(params_.spot_count));
      rs->set_f_d_n(params_.f_d_n);
      rs->set_f_max_n(params_.f_max_n);
      rs->set_config_name(params_.config_name);
    });
    resume_stage_ = Stage::kHome;
  }
  hold_reason_ = kHoldStartup;
  Enter(Stage::kStartupHold, t);
}

void TaskMachine::StepHold(const Tick& k) {
  if (k.ok) {
    if (HealthyLongEnough(k.t)) {
      hold_reason_ = kHoldNone;
      // An approach is never continued after a hold (docs/METHOD.md §Safety): its attempt ends, the tool
      // retracts and goes home, and the spot is approached anew (or failed, after max_retries aborts).
      if (resume_stage_ == Stage::kServo) {
        Abort(operator_interrupted_ ? journal::OPERATOR_PAUSE : journal::HOLD_INTERRUPTED, k.s.force_n, k.t);
      } else {
        Enter(resume_stage_, k.t);
      }
      return;
    }
  } else {
    ok_since_ns_ = -1;
    hold_reason_ = k.reason;
  }
  if (!paused_ && Seconds(k.t - hold_since_ns_) > params_.hold_fault_s) {
    EnterFault("held longer than " + std::to_string(params_.hold_fault_s) + " s (hold reason " +
                   std::to_string(hold_reason_) + ")",
               k.t);
  }
}

void TaskMachine::StepHome(const Tick& k) {
  stage_active_s_ += k.dt;
  if (Answers(k.s, Mode::kHome) && k.s.converged) {
    Journal(k.t, [](journal::Record* r) { r->mutable_home_reached(); });
    Enter(Stage::kSelect, k.t);
  } else if (stage_active_s_ > params_.home_timeout_s) {
    EnterFault("home not reached within task.home_timeout_s = " + std::to_string(params_.home_timeout_s) + " s",
               k.t);
  }
}

void TaskMachine::StepSelect(int64_t t) {
  const int next = progress_.NextPendingSpot();
  if (next < 0) {
    Journal(t, [&](journal::Record* r) {
      r->mutable_run_done()->set_done(static_cast<uint32_t>(progress_.DoneCount()));
      r->mutable_run_done()->set_failed(static_cast<uint32_t>(progress_.FailedCount()));
    });
    spot_ = -1;
    Enter(Stage::kDone, t);
    return;
  }
  spot_ = next;
  Journal(t, [&](journal::Record* r) {
    r->mutable_spot_selected()->set_spot(static_cast<uint32_t>(next));
    r->mutable_spot_selected()->set_attempt(progress_.spots[next].attempts + 1);
  });
  metrics_.Clear();
  metrics_.set_attempts(progress_.spots[next].attempts);
  attempt_active_ = true;
  attempt_active_s_ = 0;
  prev_force_valid_ = false;
  Enter(Stage::kServo, t);
}

void TaskMachine::StepServo(const Tick& k) {
  attempt_active_s_ += k.dt;
  // With f_d = 0 (parity) there is no contact to wait for: the dwell starts once the image converged.
  if (Answers(k.s, Mode::kServo) &&
      (params_.f_d_n > 0 ? k.s.in_contact : k.s.servo_error_px <= params_.servo_error_threshold_px)) {
    if (!metrics_.has_time_to_contact_s()) metrics_.set_time_to_contact_s(attempt_active_s_);
    Enter(Stage::kDwell, k.t);
  } else if (attempt_active_s_ > params_.servo_timeout_s) {
    Abort(journal::SERVO_TIMEOUT, k.s.force_n, k.t);
  }
}

void TaskMachine::StepDwell(const Tick& k) {
  attempt_active_s_ += k.dt;
  if (Answers(k.s, Mode::kServo) && DwellSample(k.s, k.t)) {
    Journal(k.t, [&](journal::Record* r) { r->mutable_stitching()->set_spot(static_cast<uint32_t>(spot_)); });
    Enter(Stage::kStitchClose, k.t);
  } else if (attempt_active_s_ > params_.servo_timeout_s) {
    Abort(journal::SERVO_TIMEOUT, k.s.force_n, k.t);
  }
}

void TaskMachine::StepStitchClose(const Tick& k) {
  attempt_active_s_ += k.dt;
  if (Seconds(k.t - stage_start_ns_) + 1e-9 >= params_.jaw_phase_s) Enter(Stage::kStitchOpen, k.t);
}

void TaskMachine::StepStitchOpen(const Tick& k) {
  attempt_active_s_ += k.dt;
  if (Seconds(k.t - stage_start_ns_) + 1e-9 >= params_.jaw_phase_s) {
    metrics_.set_time_to_done_s(attempt_active_s_);
    Stitched(k.t);
  }
}

void TaskMachine::StepVerifyHold(const Tick& k) {
  if (!k.ok) {
    ok_since_ns_ = -1;
    hold_reason_ = k.reason;
  } else if (!k.s.in_contact) {
    Abort(journal::RESUME_CHECK_FAILED, k.s.force_n, k.t);
    return;
  } else if (HealthyLongEnough(k.t)) {
    hold_reason_ = kHoldNone;
    Enter(Stage::kVerifyDwell, k.t);
    return;
  }
  if (!paused_ && Seconds(k.t - hold_since_ns_) > params_.hold_fault_s) {
    EnterFault("resume check: held longer than " + std::to_string(params_.hold_fault_s) + " s", k.t);
  }
}

void TaskMachine::StepVerifyDwell(const Tick& k) {
  if (k.s.present && !k.s.in_contact) {
    Abort(journal::RESUME_CHECK_FAILED, k.s.force_n, k.t);
  } else if (Answers(k.s, Mode::kServo) && DwellSample(k.s, k.t)) {
    metrics_.set_confirmed_on_resume(true);
    Stitched(k.t);
  } else if (Seconds(k.t - stage_start_ns_) > params_.resume_check_timeout_s) {
    Abort(journal::RESUME_CHECK_FAILED, k.s.force_n, k.t);
  }
}

void TaskMachine::StepRetract(const Tick& k) {
  stage_active_s_ += k.dt;
  if (Answers(k.s, Mode::kRetract) && k.s.converged) {
    Journal(k.t, [&](journal::Record* r) {
      r->mutable_retracted()->set_spot(static_cast<uint32_t>(std::max(spot_, 0)));
    });
    Enter(Stage::kHome, k.t);
  } else if (stage_active_s_ > params_.home_timeout_s) {
    EnterFault("retract not done within task.home_timeout_s = " + std::to_string(params_.home_timeout_s) + " s",
               k.t);
  }
}

void TaskMachine::Fill(StepOutput* out) {
  switch (stage_) {
    case Stage::kHome:
    case Stage::kSelect: out->mode = Mode::kHome; break;
    case Stage::kServo:
    case Stage::kDwell:
    case Stage::kStitchClose:
    case Stage::kStitchOpen:
    case Stage::kVerifyDwell: out->mode = Mode::kServo; break;
    case Stage::kRetract: out->mode = Mode::kRetract; break;
    default: out->mode = Mode::kHold; break;
  }
  const bool spotless = stage_ == Stage::kHome || stage_ == Stage::kSelect || stage_ == Stage::kDone ||
                        stage_ == Stage::kInit;
  out->target_spot = spotless ? -1 : spot_;
  // The jaw moves only in STITCH; a hold keeps the last jaw command.
  if (stage_ == Stage::kStitchClose) {
    jaw_rad_ = params_.jaw_closed_rad;
  } else if (stage_ == Stage::kStitchOpen) {
    jaw_rad_ = params_.jaw_open_rad;
  } else if (out->mode != Mode::kHold) {
    jaw_rad_ = params_.jaw_rest_rad;
  }
  out->jaw_rad = jaw_rad_;
  out->phase = phase();
  out->current_spot = out->target_spot;
  out->spot_count = params_.spot_count;
  for (int i = 0; i < kMaxSpots; ++i) {
    SpotColour c = SpotColour::kPending;
    if (i < params_.spot_count) {
      const auto st = progress_.spots[i].state;
      if (st == journal::SPOT_STATE_DONE) {
        c = SpotColour::kDone;
      } else if (st == journal::SPOT_STATE_FAILED) {
        c = SpotColour::kFailed;
      } else if (i == spot_ && attempt_active_) {
        c = SpotColour::kTarget;
      }
    }
    out->colours[i] = c;
    out->attempts[i] = i < params_.spot_count ? progress_.spots[i].attempts : 0;
  }
  out->done_count = progress_.DoneCount();
  out->failed_count = progress_.FailedCount();
  const bool holding = stage_ == Stage::kHold || stage_ == Stage::kStartupHold || stage_ == Stage::kVerifyHold;
  out->hold_reason = holding ? hold_reason_ : kHoldNone;
}

}  // namespace hfv::supervisor
