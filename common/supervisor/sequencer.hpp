// The task state machine bound to its journal directory: what hfv-supervisor runs each tick.
//
//   <dir>/journal.hfvj        append-only records (common/journal), the authority
//   <dir>/journal.hfvj.lock   the exclusive lock of the one supervisor writing it (journal::JournalLock)
//   <dir>/snapshot.pb         atomically replaced summary, rewritten after every step that journalled records
//   <dir>/journal.hfvj.torn-N a torn tail cut off at offset N when the journal was reopened (kept for inspection)
//
// Opening replays the journal (tolerating a torn tail), refuses a corrupt or self-contradictory one, and
// checks that the snapshot does not know of records the journal lacks (a lost record). Each Step journals the
// machine's records, each fsync'd, before it returns, so the output may be published only after them; if a
// record cannot be written the machine enters FAULT and the output is a hold.
#pragma once

#include <cstdint>
#include <string>

#include "journal/journal.hpp"
#include "supervisor/progress.hpp"
#include "supervisor/task_machine.hpp"

namespace hfv::supervisor {

struct OpenReport {
  uint64_t records_replayed = 0;
  bool torn_tail = false;
  std::string torn_reason;
  uint64_t torn_bytes = 0;
  bool snapshot_found = false;
};

class Sequencer {
 public:
  /// Creates `dir` if needed and locks the journal. Throws journal::JournalError (held by another process, I/O,
  /// corruption, lost records) or ReplayError.
  Sequencer(const Params& params, const std::string& dir);

  /// One tick of the machine; its records are durable when this returns. Not real-time safe when records are
  /// written (fsync), allocation-free otherwise.
  void Step(const StepInput& in, StepOutput* out);
  /// Enters FAULT for a reason found outside the machine (e.g. the clock is gone), journals it (best effort) and
  /// fills *out; nothing if the run already ended (DONE or FAULT).
  void Fault(const std::string& why, int64_t sim_time_ns, StepOutput* out);

  /// The records journalled by the last Step (for logging).
  const std::vector<journal::Record>& LastRecords() { return machine_.Events(); }

  const OpenReport& open_report() const { return report_; }
  const TaskMachine& machine() const { return machine_; }
  const std::string& journal_path() const { return journal_path_; }
  /// Test hook: see journal::JournalWriter::InjectFailure.
  void InjectJournalFailure(int err, uint64_t after) { writer_.InjectFailure(err, after); }
  const std::string& snapshot_path() const { return snapshot_path_; }
  /// Records written since the Sequencer was created.
  uint64_t records_written() const { return written_; }

  static std::string JournalPath(const std::string& dir) { return dir + "/journal.hfvj"; }
  static std::string SnapshotPath(const std::string& dir) { return dir + "/snapshot.pb"; }

 private:
  static std::string Prepare(const std::string& dir);  // makes the directory; the journal's path
  static Progress Open(const Params& params, const std::string& dir, OpenReport* report,
                       journal::ReadResult* read);

  std::string journal_path_;
  std::string snapshot_path_;
  journal::JournalLock lock_;  // before anything reads the journal
  OpenReport report_;
  journal::ReadResult read_;
  TaskMachine machine_;
  journal::JournalWriter writer_;
  uint64_t written_ = 0;
};

}  // namespace hfv::supervisor
