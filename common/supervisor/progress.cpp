#include "supervisor/progress.hpp"

#include <algorithm>

namespace hfv::supervisor {

int Progress::DoneCount() const {
  int n = 0;
  for (int i = 0; i < spot_count; ++i) n += spots[i].state == journal::SPOT_STATE_DONE ? 1 : 0;
  return n;
}

int Progress::FailedCount() const {
  int n = 0;
  for (int i = 0; i < spot_count; ++i) n += spots[i].state == journal::SPOT_STATE_FAILED ? 1 : 0;
  return n;
}

int Progress::NextPendingSpot() const {
  for (int i = 0; i < spot_count; ++i) {
    if (spots[i].state == journal::SPOT_STATE_PENDING) return i;
  }
  return -1;
}

namespace {

int SpotOf(const journal::Record& r) {
  switch (r.kind_case()) {
    case journal::Record::kSpotSelected: return static_cast<int>(r.spot_selected().spot());
    case journal::Record::kStitching: return static_cast<int>(r.stitching().spot());
    case journal::Record::kStitched: return static_cast<int>(r.stitched().spot());
    case journal::Record::kSpotAborted: return static_cast<int>(r.spot_aborted().spot());
    case journal::Record::kSpotFailed: return static_cast<int>(r.spot_failed().spot());
    case journal::Record::kRetracted: return static_cast<int>(r.retracted().spot());
    default: return -1;
  }
}

}  // namespace

void Apply(Progress& p, const journal::Record& r) {
  const auto fail = [&](const std::string& why) {
    return ReplayError("journal record seq " + std::to_string(r.seq()) + ": " + why);
  };
  const int spot = SpotOf(r);
  if (r.kind_case() != journal::Record::kRunStarted && !p.started) throw fail("a record before RunStarted");
  if (spot >= 0 && spot >= p.spot_count) {
    throw fail("spot " + std::to_string(spot) + " out of range (" + std::to_string(p.spot_count) + " spots)");
  }
  const auto require_pending = [&](const char* what) {
    if (p.spots[spot].state != journal::SPOT_STATE_PENDING) {
      throw fail(std::string(what) + " of spot " + std::to_string(spot) + ", which is already " +
                 journal::SpotState_Name(p.spots[spot].state));
    }
  };
  switch (r.kind_case()) {
    case journal::Record::kRunStarted:
      if (p.started) throw fail("a second RunStarted");
      if (r.run_started().spot_count() < 1 || r.run_started().spot_count() > kMaxSpots) {
        throw fail("spot_count " + std::to_string(r.run_started().spot_count()) + " outside 1.." +
                   std::to_string(kMaxSpots));
      }
      p.started = true;
      p.spot_count = static_cast<int>(r.run_started().spot_count());
      break;
    case journal::Record::kSpotSelected:
      require_pending("selection");
      if (p.unconfirmed_stitch >= 0) throw fail("selection while the stitch of another spot is unconfirmed");
      p.spots[spot].attempts = r.spot_selected().attempt();
      p.near_skin = true;
      break;
    case journal::Record::kStitching:
      require_pending("stitching");
      p.unconfirmed_stitch = spot;
      p.near_skin = true;
      break;
    case journal::Record::kStitched:
      if (p.spots[spot].state == journal::SPOT_STATE_DONE) throw fail("spot " + std::to_string(spot) + " stitched twice");
      require_pending("stitched");
      if (p.unconfirmed_stitch != spot) throw fail("stitched spot " + std::to_string(spot) + " without stitching");
      p.spots[spot].state = journal::SPOT_STATE_DONE;
      p.spots[spot].metrics = r.stitched().metrics();
      p.unconfirmed_stitch = -1;
      p.near_skin = true;
      break;
    case journal::Record::kSpotAborted:
      require_pending("abort");
      // An operator's pause is not a failed attempt: it does not count against task.max_retries.
      if (r.spot_aborted().reason() != journal::OPERATOR_PAUSE) p.spots[spot].aborts++;
      if (p.unconfirmed_stitch == spot) p.unconfirmed_stitch = -1;
      p.near_skin = true;
      break;
    case journal::Record::kSpotFailed:
      require_pending("failure");
      if (p.unconfirmed_stitch == spot) throw fail("failure of spot " + std::to_string(spot) + " with an unconfirmed stitch");
      p.spots[spot].state = journal::SPOT_STATE_FAILED;
      p.spots[spot].metrics = r.spot_failed().metrics();
      break;
    case journal::Record::kRetracted:
    case journal::Record::kHomeReached:
      p.near_skin = false;
      break;
    case journal::Record::kRunDone:
      if (p.NextPendingSpot() >= 0) throw fail("RunDone with spot " + std::to_string(p.NextPendingSpot()) + " pending");
      p.run_done = true;
      break;
    case journal::Record::kOperatorCommand:
      p.last_operator_request = std::max(p.last_operator_request, r.operator_command().request_id());
      break;
    case journal::Record::kResumed:
    case journal::Record::kFault:
      break;
    case journal::Record::KIND_NOT_SET:
      throw fail("record without a kind");
  }
  if (spot >= 0) p.last_spot = spot;
  p.records++;
}

Progress Replay(const std::vector<journal::Record>& records, int expected_spot_count) {
  Progress p;
  for (const auto& r : records) Apply(p, r);
  if (p.started && p.spot_count != expected_spot_count) {
    throw ReplayError("the journal's run has " + std::to_string(p.spot_count) + " spots, the config " +
                      std::to_string(expected_spot_count) + ": use a new journal directory for a different task");
  }
  return p;
}

journal::Snapshot ToSnapshot(const Progress& p, int64_t sim_time_ns) {
  journal::Snapshot s;
  s.set_last_seq(p.records == 0 ? 0 : p.records - 1);
  s.set_sim_time_ns(sim_time_ns);
  s.set_run_done(p.run_done);
  for (int i = 0; i < p.spot_count; ++i) {
    auto* sp = s.add_spots();
    sp->set_state(p.spots[i].state);
    sp->set_attempts(p.spots[i].attempts);
    sp->set_aborts(p.spots[i].aborts);
    *sp->mutable_metrics() = p.spots[i].metrics;
  }
  return s;
}

}  // namespace hfv::supervisor
