// What a journal implies about the task (docs/METHOD.md §Safety): per spot done / failed / pending, attempts, aborts,
// metrics, and what a restart must do first. One rule set (Apply) serves both the live state machine and the
// replay of a journal after a restart, so they cannot disagree. No DDS, no files.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "hfv/journal/journal.pb.h"

namespace hfv::supervisor {

inline constexpr int kMaxSpots = 16;  // = hfv::msg::kMaxSpots

/// A journal whose records contradict each other (a spot stitched twice, "stitched" without "stitching",
/// a spot index out of range, a different spot count than the config): the supervisor refuses to resume.
class ReplayError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SpotProgress {
  journal::SpotState state = journal::SPOT_STATE_PENDING;
  uint32_t attempts = 0;  ///< selections of the spot so far
  uint32_t aborts = 0;    ///< aborted attempts so far
  journal::SpotMetrics metrics;
};

struct Progress {
  bool started = false;   ///< a RunStarted record exists
  bool run_done = false;  ///< a RunDone record exists
  int spot_count = 0;     ///< from RunStarted
  std::array<SpotProgress, kMaxSpots> spots{};
  /// A spot whose "stitching" has no "stitched" (nor an abort) after it: -1 if none. A restart must confirm it
  /// by the resume check, never by a second jaw cycle.
  int unconfirmed_stitch = -1;
  /// The spot of the last spot record (selected, stitching, stitched, aborted, failed): -1 if none.
  int last_spot = -1;
  /// The tool may be at the skin: a spot was selected, stitched or aborted after the last Retracted /
  /// HomeReached. A restart then retracts before it goes home.
  bool near_skin = false;
  uint64_t records = 0;  ///< records applied
  /// The largest request_id of the OperatorCommand records: a restarted supervisor does not act again on a
  /// request it journalled (hfv/operator is latched).
  uint64_t last_operator_request = 0;

  int DoneCount() const;
  int FailedCount() const;
  /// The lowest-index pending spot (the next unfinished one), or -1 when every spot is done or failed.
  int NextPendingSpot() const;
};

/// Applies one record. Throws ReplayError (naming the record's seq) on a record that contradicts `p`.
void Apply(Progress& p, const journal::Record& record);

/// Applies every record from a fresh Progress; `expected_spot_count` (from the config) must match the journal's
/// RunStarted. Throws ReplayError.
Progress Replay(const std::vector<journal::Record>& records, int expected_spot_count);

/// The snapshot of `p` (last_seq = p.records - 1).
journal::Snapshot ToSnapshot(const Progress& p, int64_t sim_time_ns);

}  // namespace hfv::supervisor
