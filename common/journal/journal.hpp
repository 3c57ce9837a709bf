// The supervisor's durable progress (docs/METHOD.md §Safety: no spot stitched twice, none skipped, no record lost):
// an append-only journal of hfv.journal.Record (proto/hfv/journal/journal.proto) and an atomically replaced
// snapshot. Files only, no DDS.
//
// Journal file format (little-endian):
//   file header   8 bytes  "HFVJNL1\n"
//   per record    u32 length | u32 CRC-32 of the 4 length bytes | u32 CRC-32 of the payload | payload
//                 (payload: a serialised Record, at most kMaxRecordBytes)
// Each record is written with one write() and fsync'd before Append returns.
//
// Reading (ReadJournal) stops at a torn tail, the only damage a crash while appending can leave: fewer than 12
// bytes of a frame header, a zero-filled tail (a file system that extended the file but not its data), a
// payload cut short by the end of the file, or a CRC mismatch of the last record. Everything before it is
// returned and the tail is reported. Damage anywhere else (a bad header CRC followed by non-zero bytes, a bad
// payload CRC followed by more data, a payload that does not parse, a gap in seq) is corruption: ReadJournal
// throws JournalError with the file, the byte offset and the reason, and nothing is resumed from that file.
//
// Snapshot format: "HFVSNP1\n" | u32 length | u32 CRC-32 of the payload | serialised Snapshot. Written to
// "<path>.tmp", fsync'd, renamed over <path>, then the directory is fsync'd; a leftover "<path>.tmp" (a crash
// before the rename) is never read.
//
// Not real-time safe: each call does file I/O and fsync (the supervisor appends a few records per spot).
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "hfv/journal/journal.pb.h"

namespace hfv::journal {

class JournalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline constexpr char kJournalMagic[8] = {'H', 'F', 'V', 'J', 'N', 'L', '1', '\n'};
inline constexpr char kSnapshotMagic[8] = {'H', 'F', 'V', 'S', 'N', 'P', '1', '\n'};
inline constexpr size_t kFrameHeaderBytes = 12;
inline constexpr uint32_t kMaxRecordBytes = 1u << 20;

/// What ReadJournal found.
struct ReadResult {
  std::vector<Record> records;  ///< every intact record, in file order (seq 0, 1, ...)
  uint64_t valid_bytes = 0;     ///< file offset after the last intact record (0: no file or not even a header)
  uint64_t file_bytes = 0;      ///< size of the file (0 if it does not exist)
  bool torn_tail = false;       ///< bytes after valid_bytes were a torn record and were not returned
  std::string torn_reason;      ///< why the tail is torn, with its offset
};

/// Reads the journal at `path`; a missing file is an empty journal. Throws JournalError on corruption (see top)
/// and on I/O errors.
ReadResult ReadJournal(const std::string& path);

/// ReadJournal on the bytes of a journal file already in memory; `path` names it in errors.
ReadResult ParseJournal(const std::string& data, const std::string& path);

/// Appends records to a journal. Opening cuts a torn tail off (after copying its bytes to
/// "<path>.torn-<offset>" for inspection) so that new records never follow garbage.
class JournalWriter {
 public:
  /// `existing` is what ReadJournal(path) returned just before. Creates the file (with its header, fsync'd,
  /// and the directory fsync'd) if it has none. Throws JournalError.
  JournalWriter(std::string path, const ReadResult& existing);
  ~JournalWriter();
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;

  /// Sets record.seq (and wall_time_ns) and appends it durably: returns once the record is fsync'd. False on
  /// any failure (LastError() says why); after a failure every later Append fails too, since the file may end
  /// in a partial record that only the next ReadJournal can cut off.
  bool Append(Record& record);

  /// A test hook (hfv-supervisor --inject-journal-error): the Append after `after` more successful ones writes
  /// the first half of its frame, then fails with errno `err`, as a full disk (ENOSPC) or a failing device (EIO)
  /// would; the journal then ends in a torn record, as it would after the real failure.
  void InjectFailure(int err, uint64_t after) {
    inject_errno_ = err;
    inject_after_ = after;
  }

  uint64_t NextSeq() const { return next_seq_; }
  const std::string& LastError() const { return last_error_; }
  const std::string& Path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t next_seq_ = 0;
  bool failed_ = false;
  std::string last_error_;
  std::string buffer_;
  int inject_errno_ = 0;
  uint64_t inject_after_ = 0;
};

/// One writer per journal: an exclusive POSIX record lock (fcntl F_SETLK, F_WRLCK) on "<journal path>.lock",
/// which holds the holder's pid as text. The kernel releases it when the holder ends, however it ends (kill -9
/// included), so a stale lock file never blocks a restart. Take it before reading the journal: a second
/// process must not even cut a torn tail off a journal that is being written.
class JournalLock {
 public:
  /// Throws JournalError naming the lock file and the holder's pid when another process holds it, or on I/O
  /// errors.
  explicit JournalLock(const std::string& journal_path);
  ~JournalLock();
  JournalLock(const JournalLock&) = delete;
  JournalLock& operator=(const JournalLock&) = delete;

  const std::string& Path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

/// The snapshot file's bytes for `snapshot` (magic, length, CRC, payload).
std::string EncodeSnapshot(const Snapshot& snapshot);

/// Atomically replaces the snapshot at `path` (tmp, fsync, rename, fsync of the directory). Throws JournalError.
void WriteSnapshot(const std::string& path, const Snapshot& snapshot);

/// The snapshot at `path`, or nothing if there is none. "<path>.tmp" is ignored. Throws JournalError if the
/// file exists but is damaged (the rename makes a half-written snapshot impossible, so damage is corruption).
std::optional<Snapshot> ReadSnapshot(const std::string& path);

/// ReadSnapshot on the bytes of a snapshot file already in memory; `path` names it in errors. Throws JournalError.
Snapshot ParseSnapshot(const std::string& data, const std::string& path);

/// fsync of a directory, so that a create or rename inside it is durable. Throws JournalError.
void SyncDirectory(const std::string& dir);

/// Creates `dir` and its missing parents (mode 0755). Throws JournalError.
void MakeDirectories(const std::string& dir);

}  // namespace hfv::journal
