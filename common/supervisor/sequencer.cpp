#include "supervisor/sequencer.hpp"

namespace hfv::supervisor {

std::string Sequencer::Prepare(const std::string& dir) {
  journal::MakeDirectories(dir);
  return JournalPath(dir);
}

Progress Sequencer::Open(const Params& params, const std::string& dir, OpenReport* report,
                         journal::ReadResult* read) {
  journal::MakeDirectories(dir);
  const std::string jpath = JournalPath(dir);
  *read = journal::ReadJournal(jpath);
  report->records_replayed = read->records.size();
  report->torn_tail = read->torn_tail;
  report->torn_reason = read->torn_reason;
  report->torn_bytes = read->file_bytes - read->valid_bytes;
  Progress p = Replay(read->records, params.spot_count);
  const auto snapshot = journal::ReadSnapshot(SnapshotPath(dir));
  report->snapshot_found = snapshot.has_value();
  if (snapshot && snapshot->last_seq() + 1 > read->records.size()) {
    throw journal::JournalError("journal '" + jpath + "' has " + std::to_string(read->records.size()) +
                                " records but the snapshot saw up to seq " + std::to_string(snapshot->last_seq()) +
                                ": records were lost; refusing to resume");
  }
  return p;
}

Sequencer::Sequencer(const Params& params, const std::string& dir)
    : journal_path_(JournalPath(dir)),
      snapshot_path_(SnapshotPath(dir)),
      lock_(Prepare(dir)),
      machine_(params, Open(params, dir, &report_, &read_)),
      writer_(journal_path_, read_) {
  read_.records.clear();
  read_.records.shrink_to_fit();
}

void Sequencer::Fault(const std::string& why, int64_t sim_time_ns, StepOutput* out) {
  if (machine_.phase() == Phase::kDone || machine_.phase() == Phase::kFault) return;
  machine_.Fault(why, sim_time_ns);
  for (auto& r : machine_.Events()) {
    if (writer_.Append(r)) ++written_;  // best effort: the journal may be what failed
  }
  machine_.Output(out);
}

void Sequencer::Step(const StepInput& in, StepOutput* out) {
  const auto fault = [&](const std::string& why) { Fault(why, in.sim_time_ns, out); };
  try {
    machine_.Step(in, out);
  } catch (const ReplayError& e) {
    // The machine decided something its own rules reject: a bug; stop rather than act on it.
    fault(std::string("internal: ") + e.what());
    return;
  }
  auto& records = machine_.Events();
  if (records.empty()) return;
  for (auto& r : records) {
    if (r.has_resumed()) r.mutable_resumed()->set_torn_bytes_dropped(report_.torn_bytes);
    if (!writer_.Append(r)) {
      fault("journal: " + writer_.LastError());
      return;
    }
    ++written_;
  }
  try {
    journal::WriteSnapshot(snapshot_path_, ToSnapshot(machine_.progress(), in.sim_time_ns));
  } catch (const journal::JournalError& e) {
    fault(std::string("snapshot: ") + e.what());
  }
}

}  // namespace hfv::supervisor
