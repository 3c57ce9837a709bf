// Journal and snapshot on real files: round trip, torn tails at every byte of the last record, mid-file
// corruption at every byte of a middle record, snapshot atomicity.
#include "journal/journal.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "journal/crc32.hpp"

namespace hfv::journal {
namespace {

namespace fs = std::filesystem;

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/hfv_journal_test_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    path_ = dir_ + "/journal.hfvj";
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Bytes() const {
    std::ifstream f(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }
  void SetBytes(const std::string& b) const {
    std::ofstream f(path_, std::ios::binary | std::ios::trunc);
    f << b;
  }

  // Writes `n` records (spot_selected i) and returns the file offsets where each record starts, plus the end.
  std::vector<uint64_t> WriteRecords(int n) {
    std::vector<uint64_t> starts;
    JournalWriter w(path_, ReadJournal(path_));
    for (int i = 0; i < n; ++i) {
      starts.push_back(fs::file_size(path_));
      Record r;
      r.set_sim_time_ns(1000 * i);
      r.mutable_spot_selected()->set_spot(static_cast<uint32_t>(i));
      r.mutable_spot_selected()->set_attempt(1);
      EXPECT_TRUE(w.Append(r)) << w.LastError();
    }
    starts.push_back(fs::file_size(path_));
    return starts;
  }

  std::string dir_, path_;
};

TEST(Crc32, MatchesTheStandardCheckValueAndChains) {
  const std::string s = "123456789";
  EXPECT_EQ(Crc32(s.data(), s.size()), 0xCBF43926u);  // the CRC-32/ISO-HDLC check value
  EXPECT_EQ(Crc32(s.data() + 4, 5, Crc32(s.data(), 4)), 0xCBF43926u);
  EXPECT_EQ(Crc32(nullptr, 0), 0u);
}

TEST_F(TempDir, RecordsRoundTripAndAppendingContinuesTheSequence) {
  WriteRecords(3);
  {
    JournalWriter w(path_, ReadJournal(path_));
    EXPECT_EQ(w.NextSeq(), 3u);
    Record r;
    r.mutable_stitched()->set_spot(7);
    r.mutable_stitched()->mutable_metrics()->set_dwell_mean_force_n(0.501);
    ASSERT_TRUE(w.Append(r));
  }
  const ReadResult got = ReadJournal(path_);
  EXPECT_FALSE(got.torn_tail);
  ASSERT_EQ(got.records.size(), 4u);
  for (uint64_t i = 0; i < 3; ++i) {
    EXPECT_EQ(got.records[i].seq(), i);
    EXPECT_EQ(got.records[i].spot_selected().spot(), i);
    EXPECT_EQ(got.records[i].sim_time_ns(), static_cast<int64_t>(1000 * i));
  }
  EXPECT_EQ(got.records[3].stitched().spot(), 7u);
  EXPECT_DOUBLE_EQ(got.records[3].stitched().metrics().dwell_mean_force_n(), 0.501);
  EXPECT_EQ(got.valid_bytes, got.file_bytes);
}

TEST_F(TempDir, MissingFileIsAnEmptyJournalAndANewOneGetsAHeader) {
  EXPECT_TRUE(ReadJournal(path_).records.empty());
  EXPECT_FALSE(fs::exists(path_));
  { JournalWriter w(path_, ReadJournal(path_)); }
  EXPECT_EQ(Bytes(), std::string(kJournalMagic, sizeof(kJournalMagic)));
}

// A crash while appending leaves a prefix of the last frame: cut the file at every byte inside the last
// record; the first records must all come back, the tail be reported, and a reopened writer must continue.
TEST_F(TempDir, TornLastRecordAtEveryByteLosesNothingBeforeIt) {
  const auto starts = WriteRecords(4);
  const std::string full = Bytes();
  for (uint64_t cut = starts[3] + 1; cut < starts[4]; ++cut) {
    SCOPED_TRACE("cut at " + std::to_string(cut));
    SetBytes(full.substr(0, cut));
    const ReadResult r = ReadJournal(path_);
    ASSERT_EQ(r.records.size(), 3u);
    EXPECT_TRUE(r.torn_tail);
    EXPECT_EQ(r.valid_bytes, starts[3]);
    EXPECT_FALSE(r.torn_reason.empty());
  }
  // Reopen on the last cut: the tail is saved aside and cut off, and the next record follows record 2.
  const ReadResult before = ReadJournal(path_);
  {
    JournalWriter w(path_, before);
    Record r;
    r.mutable_home_reached();
    ASSERT_TRUE(w.Append(r));
  }
  const ReadResult after = ReadJournal(path_);
  EXPECT_FALSE(after.torn_tail);
  ASSERT_EQ(after.records.size(), 4u);
  EXPECT_TRUE(after.records[3].has_home_reached());
  EXPECT_EQ(after.records[3].seq(), 3u);
  const std::string torn_file = path_ + ".torn-" + std::to_string(starts[3]);
  ASSERT_TRUE(fs::exists(torn_file));
  EXPECT_EQ(fs::file_size(torn_file), before.file_bytes - starts[3]);
}

TEST_F(TempDir, ZeroFilledTailAndBadLastCrcAreTorn) {
  const auto starts = WriteRecords(3);
  const std::string full = Bytes();
  SetBytes(full + std::string(4096, '\0'));
  ReadResult r = ReadJournal(path_);
  EXPECT_EQ(r.records.size(), 3u);
  EXPECT_TRUE(r.torn_tail);
  EXPECT_NE(r.torn_reason.find("zero"), std::string::npos) << r.torn_reason;

  std::string flipped = full;
  flipped[full.size() - 1] ^= 0x20;  // last payload byte of the last record
  SetBytes(flipped);
  r = ReadJournal(path_);
  EXPECT_EQ(r.records.size(), 2u);
  EXPECT_TRUE(r.torn_tail);
  EXPECT_EQ(r.valid_bytes, starts[2]);
}

// Damage followed by intact records cannot come from a crash: every single-byte change inside a middle
// record must be refused with the offset, never silently skipped or truncated.
TEST_F(TempDir, CorruptionInTheMiddleIsRefusedAtEveryByte) {
  const auto starts = WriteRecords(5);
  const std::string full = Bytes();
  for (uint64_t at = starts[2]; at < starts[3]; ++at) {
    SCOPED_TRACE("byte " + std::to_string(at));
    std::string bad = full;
    bad[at] = static_cast<char>(bad[at] ^ 0x5A);
    SetBytes(bad);
    try {
      const ReadResult r = ReadJournal(path_);
      FAIL() << "accepted a corrupt journal: " << r.records.size() << " records, torn " << r.torn_tail;
    } catch (const JournalError& e) {
      EXPECT_NE(std::string(e.what()).find("corrupt at byte " + std::to_string(starts[2])), std::string::npos)
          << e.what();
    }
  }
  // A bad file header is refused too.
  std::string bad = full;
  bad[0] = 'X';
  SetBytes(bad);
  EXPECT_THROW(ReadJournal(path_), JournalError);
}

// A record missing between two intact ones (a lost write) breaks the seq chain: refused.
TEST_F(TempDir, AMissingMiddleRecordIsCorruption) {
  const auto starts = WriteRecords(3);
  const std::string full = Bytes();
  SetBytes(full.substr(0, starts[1]) + full.substr(starts[2]));
  try {
    ReadJournal(path_);
    FAIL() << "accepted a journal with a record missing";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("seq 2, expected 1"), std::string::npos) << e.what();
  }
}

TEST_F(TempDir, SnapshotIsReplacedAtomicallyAndALeftoverTmpIsIgnored) {
  const std::string snap = dir_ + "/snapshot.pb";
  EXPECT_FALSE(ReadSnapshot(snap).has_value());
  Snapshot a;
  a.set_last_seq(3);
  a.add_spots()->set_state(SPOT_STATE_DONE);
  WriteSnapshot(snap, a);
  Snapshot b = a;
  b.set_last_seq(9);
  b.add_spots()->set_state(SPOT_STATE_FAILED);
  WriteSnapshot(snap, b);
  EXPECT_FALSE(fs::exists(snap + ".tmp"));
  auto got = ReadSnapshot(snap);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->last_seq(), 9u);
  ASSERT_EQ(got->spots_size(), 2);

  // A crash after writing the tmp file but before the rename: a complete, valid newer snapshot in .tmp ...
  Snapshot c = b;
  c.set_last_seq(42);
  {
    std::ofstream f(snap + ".tmp", std::ios::binary);
    f << EncodeSnapshot(c);
  }
  got = ReadSnapshot(snap);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->last_seq(), 9u);
  // ... or a half-written one: still the old snapshot.
  {
    std::ofstream f(snap + ".tmp", std::ios::binary | std::ios::trunc);
    f << EncodeSnapshot(c).substr(0, 11);
  }
  got = ReadSnapshot(snap);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->last_seq(), 9u);
  // The next write replaces the leftover.
  WriteSnapshot(snap, c);
  EXPECT_EQ(ReadSnapshot(snap)->last_seq(), 42u);

  // A damaged snapshot file is an error, not "no snapshot".
  std::string bytes = EncodeSnapshot(c);
  bytes[bytes.size() - 1] ^= 1;
  {
    std::ofstream f(snap, std::ios::binary | std::ios::trunc);
    f << bytes;
  }
  EXPECT_THROW(ReadSnapshot(snap), JournalError);
}

TEST_F(TempDir, MakeDirectoriesCreatesParents) {
  const std::string d = dir_ + "/a/b/c";
  MakeDirectories(d);
  EXPECT_TRUE(fs::is_directory(d));
  MakeDirectories(d);  // idempotent
  const std::string file = dir_ + "/a/file";
  std::ofstream(file) << "x";
  EXPECT_THROW(MakeDirectories(file), JournalError);
}

// A failed append (injected: half the frame written, then ENOSPC or EIO) is reported with the errno's text, every
// later append fails too, and the journal reads back as the records before it plus a torn tail, which the next
// writer cuts off before continuing at the same seq.
TEST_F(TempDir, AFailedAppendLeavesATornTailThatTheNextWriterCutsOff) {
  for (const auto& [err, text] : {std::pair<int, std::string>{ENOSPC, "No space left on device"}, {EIO, "Input/output error"}}) {
    fs::remove(path_);
    {
      JournalWriter w(path_, ReadJournal(path_));
      w.InjectFailure(err, 2);
      for (int i = 0; i < 4; ++i) {
        Record r;
        r.mutable_spot_selected()->set_spot(static_cast<uint32_t>(i));
        EXPECT_EQ(w.Append(r), i < 2) << text << " " << i;
      }
      EXPECT_NE(w.LastError().find(text), std::string::npos) << w.LastError();
    }
    const ReadResult torn = ReadJournal(path_);
    EXPECT_EQ(torn.records.size(), 2u) << text;
    EXPECT_TRUE(torn.torn_tail) << text;
    JournalWriter again(path_, torn);
    EXPECT_EQ(again.NextSeq(), 2u);
    Record r;
    r.mutable_spot_selected()->set_spot(9);
    ASSERT_TRUE(again.Append(r)) << again.LastError();
    const ReadResult healed = ReadJournal(path_);
    EXPECT_FALSE(healed.torn_tail);
    ASSERT_EQ(healed.records.size(), 3u);
    EXPECT_EQ(healed.records[2].spot_selected().spot(), 9u);
  }
}

// One writer per journal: a second process cannot take the lock and is told the holder's pid; once the holder
// is gone (here: killed), the lock is free again, whatever the lock file still says.
TEST_F(TempDir, JournalLockIsExclusiveAcrossProcessesAndNamesTheHolder) {
  int ready[2], go[2];
  ASSERT_EQ(pipe(ready), 0);
  ASSERT_EQ(pipe(go), 0);
  const pid_t holder = fork();
  ASSERT_GE(holder, 0);
  if (holder == 0) {
    JournalLock lock(path_);
    char c = 1;
    if (write(ready[1], &c, 1) != 1) _exit(2);
    if (read(go[0], &c, 1) != 1) _exit(3);  // hold until told
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  // The test process is another process: its attempt must fail, naming the holder.
  try {
    JournalLock second(path_);
    ADD_FAILURE() << "a second process took the lock";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("held by pid " + std::to_string(holder)), std::string::npos) << e.what();
  }
  kill(holder, SIGKILL);
  int status = 0;
  ASSERT_EQ(waitpid(holder, &status, 0), holder);
  JournalLock after(path_);  // free again after the holder died
  std::ifstream f(after.Path());
  std::string pid;
  f >> pid;
  EXPECT_EQ(pid, std::to_string(getpid()));
  close(ready[0]);
  close(ready[1]);
  close(go[0]);
  close(go[1]);
}

}  // namespace
}  // namespace hfv::journal
