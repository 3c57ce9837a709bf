// libFuzzer target "journal": the supervisor's journal and snapshot readers (journal::ParseJournal and
// ParseSnapshot, what ReadJournal / ReadSnapshot run on a file's bytes) on truncated and corrupted files.
//
// Input: byte 0 holds flags, the rest is the file. Flag 1: read it as a snapshot instead of a journal.
// Flag 2: first rewrite every CRC field so that it matches (frames walked from the header as the reader
// does), so that the fuzzer gets past the CRCs to the record parsing and seq checks instead of stopping at
// almost every mutation. Properties checked:
// - the reader returns or throws JournalError, nothing else;
// - journal: valid_bytes <= file_bytes, records numbered 0, 1, ..., a torn tail exactly when bytes after
//   valid_bytes were dropped, and the intact prefix alone reads back to the same records without a torn tail;
// - snapshot: an accepted snapshot encodes (EncodeSnapshot) to bytes that read back to an equal snapshot.
#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz_check.hpp"
#include "journal/crc32.hpp"
#include "journal/journal.hpp"

namespace {

namespace journal = hfv::journal;
// Byte-wise equality (a NaN in a double field is equal to itself here, unlike MessageDifferencer).
bool SameMessage(const google::protobuf::Message& a, const google::protobuf::Message& b) {
  return a.SerializeAsString() == b.SerializeAsString();
}

// protobuf logs every string field with invalid UTF-8 it parses (and still accepts it): quiet, for speed.
const bool kQuietProtobuf = [] {
  google::protobuf::SetLogHandler([](google::protobuf::LogLevel, const char*, int, const std::string&) {});
  return true;
}();

uint32_t GetU32(const std::string& s, size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<unsigned char>(s[at + i])) << (8 * i);
  return v;
}

void PutU32(std::string& s, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + i] = static_cast<char>((v >> (8 * i)) & 0xFFu);
}

void FixJournalCrcs(std::string& file) {
  size_t at = sizeof(journal::kJournalMagic);
  while (at + journal::kFrameHeaderBytes <= file.size()) {
    const uint32_t length = GetU32(file, at);
    PutU32(file, at + 4, journal::Crc32(file.data() + at, 4));
    const size_t payload = at + journal::kFrameHeaderBytes;
    if (length > file.size() - payload) break;
    PutU32(file, at + 8, journal::Crc32(file.data() + payload, length));
    at = payload + length;
  }
}

void FixSnapshotCrc(std::string& file) {
  if (file.size() < 16) return;
  PutU32(file, 8, static_cast<uint32_t>(file.size() - 16));
  PutU32(file, 12, journal::Crc32(file.data() + 16, file.size() - 16));
}

void FuzzJournal(const std::string& file) {
  journal::ReadResult r;
  try {
    r = journal::ParseJournal(file, "fuzz.jnl");
  } catch (const journal::JournalError& e) {
    HFV_FUZZ_CHECK(std::string(e.what()).find("fuzz.jnl") != std::string::npos);
    return;
  }
  HFV_FUZZ_CHECK(r.file_bytes == file.size());
  HFV_FUZZ_CHECK(r.valid_bytes <= r.file_bytes);
  HFV_FUZZ_CHECK(r.torn_tail == (r.valid_bytes < r.file_bytes));
  HFV_FUZZ_CHECK(r.torn_tail == !r.torn_reason.empty());
  for (size_t i = 0; i < r.records.size(); ++i) HFV_FUZZ_CHECK(r.records[i].seq() == i);
  if (r.valid_bytes == 0) return;
  const journal::ReadResult prefix = journal::ParseJournal(file.substr(0, r.valid_bytes), "prefix.jnl");
  HFV_FUZZ_CHECK(!prefix.torn_tail && prefix.valid_bytes == r.valid_bytes);
  HFV_FUZZ_CHECK(prefix.records.size() == r.records.size());
  for (size_t i = 0; i < r.records.size(); ++i) {
    HFV_FUZZ_CHECK(SameMessage(prefix.records[i], r.records[i]));
  }
}

void FuzzSnapshot(const std::string& file) {
  journal::Snapshot s;
  try {
    s = journal::ParseSnapshot(file, "fuzz.snp");
  } catch (const journal::JournalError& e) {
    HFV_FUZZ_CHECK(std::string(e.what()).find("fuzz.snp") != std::string::npos);
    return;
  }
  const journal::Snapshot again = journal::ParseSnapshot(journal::EncodeSnapshot(s), "encoded.snp");
  HFV_FUZZ_CHECK(SameMessage(s, again));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const uint8_t flags = data[0];
  std::string file(reinterpret_cast<const char*>(data + 1), size - 1);
  if ((flags & 1) != 0) {
    if ((flags & 2) != 0) FixSnapshotCrc(file);
    FuzzSnapshot(file);
  } else {
    if ((flags & 2) != 0) FixJournalCrcs(file);
    FuzzJournal(file);
  }
  return 0;
}
