// MCAP writer/reader and IDL model: round trips, every CRC checked and a corrupted byte named, crash images
// (files cut anywhere) yield exactly the messages of their complete chunks, zstd chunks read back and a
// corrupted one is an error that delivers no wrong message, schemas cut from idl/hfv.idl
// re-parse to the same types.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "mcap/crc32.hpp"
#include "mcap/mcap.hpp"
#include "mcap/omgidl.hpp"

namespace {

using hfv::mcap::McapError;
namespace mcap = hfv::mcap;

std::string TempPath(const std::string& name) {
  return "/tmp/hfv_mcap_test_" + std::to_string(getpid()) + "_" + name + ".mcap";
}

std::vector<uint8_t> Slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void Dump(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

/// A deterministic message stream over three channels with sizes 0..300 bytes.
struct Corpus {
  std::vector<mcap::Message> messages;
  explicit Corpus(int n, uint32_t seed = 7) {
    std::mt19937 rng(seed);
    for (int i = 0; i < n; ++i) {
      mcap::Message m;
      m.channel_id = static_cast<uint16_t>(rng() % 3);
      m.sequence = static_cast<uint32_t>(i);
      m.log_time = 1000000ull + 1000ull * static_cast<uint64_t>(i);
      m.publish_time = m.log_time - (rng() % 500);
      m.data.resize(rng() % 301);
      for (auto& b : m.data) b = static_cast<uint8_t>(rng());
      messages.push_back(std::move(m));
    }
  }
};

void AddChannels(mcap::Writer& w) {
  const uint16_t a = w.AddSchema("test::A", "omgidl", "module test { struct A { long x; }; };");
  const uint16_t b = w.AddSchema("test::B", "omgidl", "module test { struct B { double y; }; };");
  w.AddChannel(a, "t/a", "cdr", {{"qos", "sensor"}});
  w.AddChannel(b, "t/b", "cdr");
  w.AddChannel(a, "t/a2", "cdr");
}

void Write(mcap::Writer& w, const mcap::Message& m) {
  w.WriteMessage(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data.data(), m.data.size());
}

void ExpectSame(const std::vector<mcap::Message>& got, const std::vector<mcap::Message>& want, size_t n) {
  ASSERT_EQ(got.size(), n);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(got[i].channel_id, want[i].channel_id) << i;
    EXPECT_EQ(got[i].sequence, want[i].sequence) << i;
    EXPECT_EQ(got[i].log_time, want[i].log_time) << i;
    EXPECT_EQ(got[i].publish_time, want[i].publish_time) << i;
    EXPECT_EQ(got[i].data, want[i].data) << i;
  }
}

TEST(Crc32, CheckValueAndIncrementalUpdates) {
  const std::string check = "123456789";
  EXPECT_EQ(mcap::ComputeCrc32(check.data(), check.size()), 0xCBF43926u);  // the CRC-32/ISO-HDLC check value
  std::vector<uint8_t> data(1001);
  std::mt19937 rng(3);
  for (auto& b : data) b = static_cast<uint8_t>(rng());
  const uint32_t whole = mcap::ComputeCrc32(data.data(), data.size());
  for (size_t split : {size_t{0}, size_t{1}, size_t{3}, size_t{500}, size_t{1000}, size_t{1001}}) {
    mcap::Crc32 c;
    c.Update(data.data(), split);
    c.Update(data.data() + split, data.size() - split);
    EXPECT_EQ(c.Value(), whole) << split;
  }
  data[17] ^= 0x10;
  EXPECT_NE(mcap::ComputeCrc32(data.data(), data.size()), whole);
}

TEST(Mcap, RoundTripThroughSeveralChunksWithSummary) {
  const Corpus corpus(2000);
  const std::string path = TempPath("roundtrip");
  {
    mcap::WriterOptions o;
    o.chunk_size_bytes = 16 * 1024;
    mcap::Writer w(path, o);
    AddChannels(w);
    w.AddMetadata({"run", {{"clock", "lockstep"}, {"domain", "3"}}});
    for (const auto& m : corpus.messages) Write(w, m);
    w.Close();
  }
  mcap::ReadSummary s;
  const auto got = mcap::ReadAllMessages(path, {}, &s);
  ExpectSame(got, corpus.messages, corpus.messages.size());
  EXPECT_TRUE(s.complete);
  EXPECT_TRUE(s.truncation.empty());
  EXPECT_GT(s.chunks, 10u);
  ASSERT_EQ(s.schemas.size(), 2u);
  EXPECT_EQ(s.schemas.at(1).name, "test::A");
  EXPECT_EQ(s.schemas.at(2).data, "module test { struct B { double y; }; };");
  ASSERT_EQ(s.channels.size(), 3u);
  EXPECT_EQ(s.channels.at(0).topic, "t/a");
  EXPECT_EQ(s.channels.at(0).metadata.at("qos"), "sensor");
  EXPECT_EQ(s.channels.at(2).schema_id, 1);
  ASSERT_EQ(s.metadata.size(), 1u);
  EXPECT_EQ(s.metadata[0].entries.at("domain"), "3");
  ASSERT_TRUE(s.has_statistics);
  EXPECT_EQ(s.statistics.message_count, corpus.messages.size());
  EXPECT_EQ(s.statistics.chunk_count, s.chunks);
  EXPECT_EQ(s.statistics.message_start_time, corpus.messages.front().log_time);
  EXPECT_EQ(s.statistics.message_end_time, corpus.messages.back().log_time);
  uint64_t per_channel[3] = {0, 0, 0};
  for (const auto& m : corpus.messages) per_channel[m.channel_id]++;
  for (uint16_t c = 0; c < 3; ++c) EXPECT_EQ(s.statistics.channel_message_counts.at(c), per_channel[c]);
  EXPECT_EQ(s.chunk_indexes.size(), s.chunks);
  std::remove(path.c_str());
}

TEST(Mcap, EmptyFileIsValid) {
  const std::string path = TempPath("empty");
  { mcap::Writer w(path); }
  mcap::ReadSummary s;
  EXPECT_TRUE(mcap::ReadAllMessages(path, {}, &s).empty());
  EXPECT_TRUE(s.complete);
  EXPECT_EQ(s.statistics.message_count, 0u);
  std::remove(path.c_str());
}

/// Writes the corpus in chunks of 100 messages (FlushChunk), closes, and returns the chunk indexes. Chunks are
/// uncompressed unless `compression` says (the CRC tests flip bytes of the records themselves).
std::vector<mcap::ChunkIndex> WriteHundreds(const std::string& path, const Corpus& corpus,
                                            const std::string& compression = "") {
  mcap::WriterOptions o;
  o.compression = compression;
  o.chunk_size_bytes = size_t{1} << 30;  // only explicit flushes
  mcap::Writer w(path, o);
  AddChannels(w);
  for (size_t i = 0; i < corpus.messages.size(); ++i) {
    Write(w, corpus.messages[i]);
    if ((i + 1) % 100 == 0) w.FlushChunk();
  }
  w.Close();
  mcap::ReadSummary s;
  mcap::ReadAllMessages(path, {}, &s);
  return s.chunk_indexes;
}

std::string ErrorOf(const std::string& path, const mcap::ReadOptions& o = {}) {
  try {
    mcap::ReadAllMessages(path, o);
  } catch (const McapError& e) {
    return e.what();
  }
  return "";
}

TEST(Mcap, CorruptedChunkIsDetectedWithAClearError) {
  const Corpus corpus(300);
  const std::string path = TempPath("crc");
  const auto chunks = WriteHundreds(path, corpus);
  ASSERT_EQ(chunks.size(), 3u);
  auto bytes = Slurp(path);
  // A byte in the middle of the second chunk's records.
  const uint64_t at = chunks[1].chunk_start_offset + chunks[1].chunk_length / 2;
  bytes[at] ^= 0x01;
  const std::string bad = TempPath("crc_bad");
  Dump(bad, bytes);
  const std::string err = ErrorOf(bad);
  EXPECT_NE(err.find("CRC mismatch"), std::string::npos) << err;
  EXPECT_NE(err.find("Chunk record at offset " + std::to_string(chunks[1].chunk_start_offset)), std::string::npos)
      << err;
  // Also when a truncated read is allowed: corruption is never "recovered" silently.
  mcap::ReadOptions lenient;
  lenient.allow_truncated = true;
  EXPECT_NE(ErrorOf(bad, lenient).find("CRC mismatch"), std::string::npos);
  std::remove(path.c_str());
  std::remove(bad.c_str());
}

/// A corpus that compresses: every payload repeats a short pattern.
Corpus Compressible(int n) {
  Corpus c(n);
  for (auto& m : c.messages) {
    for (size_t i = 0; i < m.data.size(); ++i) m.data[i] = static_cast<uint8_t>("hfv-zstd"[i % 8] + m.channel_id);
  }
  return c;
}

TEST(Mcap, ZstdChunksAreTheDefaultAndReadBack) {
  const Corpus corpus = Compressible(2000);
  const std::string path = TempPath("zstd");
  uint64_t stored = 0, raw = 0;
  {
    mcap::WriterOptions o;
    o.chunk_size_bytes = 16 * 1024;
    EXPECT_EQ(o.compression, "zstd");
    mcap::Writer w(path, o);
    AddChannels(w);
    for (const auto& m : corpus.messages) Write(w, m);
    w.Close();
    stored = w.ChunkBytesStored();
    raw = w.ChunkBytesUncompressed();
  }
  mcap::ReadSummary s;
  const auto got = mcap::ReadAllMessages(path, {}, &s);
  ExpectSame(got, corpus.messages, corpus.messages.size());
  ASSERT_GT(s.chunk_indexes.size(), 5u);
  uint64_t sum_compressed = 0, sum_uncompressed = 0;
  for (const auto& ci : s.chunk_indexes) {
    EXPECT_EQ(ci.compression, "zstd");
    EXPECT_LT(ci.compressed_size, ci.uncompressed_size);
    sum_compressed += ci.compressed_size;
    sum_uncompressed += ci.uncompressed_size;
  }
  EXPECT_EQ(sum_compressed, stored);
  EXPECT_EQ(sum_uncompressed, raw);
  EXPECT_LT(stored * 4, raw);  // a repeated pattern: far smaller
  std::remove(path.c_str());
}

TEST(Mcap, IncompressibleChunksAreStoredAsTheyAre) {
  // Random payloads that zstd cannot shrink are kept uncompressed, chunk by chunk.
  Corpus corpus(400);
  for (auto& m : corpus.messages) m.data.resize(300);
  std::mt19937 rng(11);
  for (auto& m : corpus.messages) {
    for (auto& b : m.data) b = static_cast<uint8_t>(rng());
  }
  const std::string path = TempPath("zstd_random");
  const auto chunks = WriteHundreds(path, corpus, "zstd");
  ASSERT_EQ(chunks.size(), 4u);
  for (const auto& ci : chunks) {
    EXPECT_LE(ci.compressed_size, ci.uncompressed_size);
    if (ci.compression.empty()) {
      EXPECT_EQ(ci.compressed_size, ci.uncompressed_size);
    }
  }
  ExpectSame(mcap::ReadAllMessages(path), corpus.messages, corpus.messages.size());
  std::remove(path.c_str());
}

TEST(Mcap, CorruptedZstdChunkIsAnErrorNeverWrongMessages) {
  const Corpus corpus = Compressible(300);
  const std::string path = TempPath("zstd_bad");
  const auto chunks = WriteHundreds(path, corpus, "zstd");
  ASSERT_EQ(chunks.size(), 3u);
  ASSERT_EQ(chunks[1].compression, "zstd");
  const auto good = Slurp(path);
  // Bytes across the second chunk's compressed records (about 200, header included) flipped in turn: every
  // read fails. Either the chunk is
  // named (a zstd error, a size mismatch or the CRC of the decompressed records), or the flip left the
  // decompressed records as they were (a bit zstd does not read) and the data section's CRC catches it; no
  // message that differs from what was written is ever delivered.
  const uint64_t records_end = chunks[1].chunk_start_offset + chunks[1].chunk_length;
  const uint64_t records_start = records_end - chunks[1].compressed_size;
  const std::string bad = TempPath("zstd_bad2");
  int named = 0, unchanged = 0;
  const uint64_t stride = std::max<uint64_t>(1, (records_end - records_start) / 200);  // about 200 flips
  for (uint64_t at = records_start; at < records_end; at += stride) {
    auto bytes = good;
    bytes[at] ^= 0x04;
    Dump(bad, bytes);
    std::vector<mcap::Message> got;
    std::string err;
    try {
      mcap::ReadFile(bad, {}, [&](const mcap::Message& m, const mcap::Channel&) { got.push_back(m); });
    } catch (const McapError& e) {
      err = e.what();
    }
    ASSERT_FALSE(err.empty()) << "flip at " << at;
    if (err.find("Chunk record at offset " + std::to_string(chunks[1].chunk_start_offset)) != std::string::npos) {
      ++named;
      ExpectSame(got, corpus.messages, 100);  // the first chunk's, none of the corrupted one's
    } else {
      ++unchanged;
      EXPECT_NE(err.find("data section CRC mismatch"), std::string::npos) << err;
      ExpectSame(got, corpus.messages, corpus.messages.size());
    }
  }
  EXPECT_GT(named, unchanged);
  EXPECT_THROW(mcap::CheckCompression("lz4"), McapError);
  mcap::WriterOptions o;
  o.compression = "lz4";
  EXPECT_THROW(mcap::Writer(TempPath("lz4"), o), McapError);
  std::remove(path.c_str());
  std::remove(bad.c_str());
}

TEST(Mcap, CorruptedDataSectionAndSummaryAreDetected) {
  const Corpus corpus(300);
  const std::string path = TempPath("crc2");
  const auto chunks = WriteHundreds(path, corpus);
  const auto good = Slurp(path);
  // The Channel records sit outside chunks, before the first one: change a letter of the topic "t/a2".
  auto bytes = good;
  const std::string topic = "t/a2";
  auto it = std::search(bytes.begin(), bytes.begin() + static_cast<long>(chunks[0].chunk_start_offset), topic.begin(),
                        topic.end());
  ASSERT_NE(it, bytes.begin() + static_cast<long>(chunks[0].chunk_start_offset));
  *(it + 3) = '3';
  const std::string bad = TempPath("crc2_bad");
  Dump(bad, bytes);
  std::string err = ErrorOf(bad);
  // The summary's copy of the channel now differs from the data section's, or the data CRC fails first.
  EXPECT_NE(err.find("data section CRC mismatch"), std::string::npos) << err;
  // A byte of the summary (last byte of the Statistics group region, before the footer).
  bytes = good;
  const size_t footer = bytes.size() - 8 - 29;
  uint64_t summary_start = 0;
  for (int i = 0; i < 8; ++i) summary_start |= static_cast<uint64_t>(bytes[footer + 9 + i]) << (8 * i);
  bytes[summary_start + 20] ^= 0x40;
  Dump(bad, bytes);
  err = ErrorOf(bad);
  EXPECT_NE(err.find("summary CRC mismatch"), std::string::npos) << err;
  // With CRC checks off the same file still reads (the flip hit a schema name's bytes or similar) or fails on
  // a consistency check, but never claims a CRC problem.
  mcap::ReadOptions no_crc;
  no_crc.validate_crcs = false;
  EXPECT_EQ(ErrorOf(bad, no_crc).find("CRC"), std::string::npos);
  std::remove(path.c_str());
  std::remove(bad.c_str());
}

TEST(Mcap, CrashImageYieldsEveryMessageOfTheClosedChunks) {
  const Corpus corpus(250);
  const std::string path = TempPath("crash");
  const std::string image = TempPath("crash_image");
  {
    mcap::WriterOptions o;
    o.chunk_size_bytes = size_t{1} << 30;
    mcap::Writer w(path, o);
    AddChannels(w);
    for (size_t i = 0; i < corpus.messages.size(); ++i) {
      Write(w, corpus.messages[i]);
      if ((i + 1) % 100 == 0) w.FlushChunk();
    }
    EXPECT_GT(w.OpenChunkAge().count(), 0);
    // What a crash now leaves on disk: the writer has flushed two chunks; 50 messages sit in the open one.
    Dump(image, Slurp(path));
  }
  EXPECT_NE(ErrorOf(image).find("truncated"), std::string::npos);
  mcap::ReadOptions lenient;
  lenient.allow_truncated = true;
  mcap::ReadSummary s;
  const auto got = mcap::ReadAllMessages(image, lenient, &s);
  EXPECT_FALSE(s.complete);
  EXPECT_NE(s.truncation.find("without a Footer"), std::string::npos) << s.truncation;
  ExpectSame(got, corpus.messages, 200);
  EXPECT_EQ(s.channels.size(), 3u);  // the channels are described even though no summary was written
  std::remove(path.c_str());
  std::remove(image.c_str());
}

TEST(Mcap, FileCutAnywhereYieldsTheMessagesOfItsCompleteChunks) {
  const Corpus corpus(300);
  const std::string path = TempPath("cut");
  const auto chunks = WriteHundreds(path, corpus);
  ASSERT_EQ(chunks.size(), 3u);
  const auto bytes = Slurp(path);
  const std::string cut = TempPath("cut_image");
  mcap::ReadOptions lenient;
  lenient.allow_truncated = true;
  std::mt19937 rng(11);
  int cuts = 0;
  for (size_t c = 0; c < chunks.size(); ++c) {
    const uint64_t begin = chunks[c].chunk_start_offset;
    const uint64_t end = begin + chunks[c].chunk_length;
    // Cuts inside chunk c (at its first bytes, at random places, one byte short of its end).
    std::vector<uint64_t> at = {begin + 1, begin + 9, end - 1};
    for (int i = 0; i < 6; ++i) at.push_back(begin + 1 + rng() % (end - begin - 1));
    for (const uint64_t n : at) {
      Dump(cut, std::vector<uint8_t>(bytes.begin(), bytes.begin() + static_cast<long>(n)));
      mcap::ReadSummary s;
      const auto got = mcap::ReadAllMessages(cut, lenient, &s);
      EXPECT_FALSE(s.complete);
      ExpectSame(got, corpus.messages, 100 * c);
      ++cuts;
    }
  }
  // Cut inside the summary: every message is there.
  Dump(cut, std::vector<uint8_t>(bytes.begin(), bytes.end() - 40));
  mcap::ReadSummary s;
  ExpectSame(mcap::ReadAllMessages(cut, lenient, &s), corpus.messages, 300);
  EXPECT_FALSE(s.complete);
  std::printf("[cut] %d cuts inside chunks checked\n", cuts);
  std::remove(path.c_str());
  std::remove(cut.c_str());
}

TEST(Mcap, NotAnMcapFile) {
  const std::string path = TempPath("notmcap");
  Dump(path, {'h', 'e', 'l', 'l', 'o', ' ', 'w', 'o', 'r', 'l', 'd'});
  EXPECT_NE(ErrorOf(path).find("not an MCAP file"), std::string::npos);
  std::remove(path.c_str());
}

TEST(Mcap, CorruptedRecordLengthIsTruncationWithoutAllocatingIt) {
  // A record whose length field says 12 GB in a file of a few dozen bytes (found by the mcap fuzz target:
  // the reader allocated the whole length before reading). It must read as truncated, using no more memory
  // than the file needs.
  const std::string path = TempPath("biglength");
  std::vector<uint8_t> bytes(mcap::kMagic, mcap::kMagic + 8);
  const uint64_t length = 12'000'000'000ull;
  bytes.push_back(static_cast<uint8_t>(mcap::Opcode::kHeader));
  for (int i = 0; i < 8; ++i) bytes.push_back(static_cast<uint8_t>(length >> (8 * i)));
  bytes.resize(bytes.size() + 40, 'x');
  Dump(path, bytes);
  rusage before{};
  getrusage(RUSAGE_SELF, &before);
  EXPECT_NE(ErrorOf(path).find("needs 12000000000 bytes, only 40 remain"), std::string::npos) << ErrorOf(path);
  mcap::ReadOptions lenient;
  lenient.allow_truncated = true;
  mcap::ReadSummary s;
  EXPECT_TRUE(mcap::ReadAllMessages(path, lenient, &s).empty());
  EXPECT_FALSE(s.complete);
  rusage after{};
  getrusage(RUSAGE_SELF, &after);
  EXPECT_LT(after.ru_maxrss - before.ru_maxrss, 64 * 1024) << "peak RSS grew by " << after.ru_maxrss - before.ru_maxrss
                                                           << " kB";
  std::remove(path.c_str());
}

// ----- IDL -----

TEST(OmgIdl, EverySchemaCutFromTheWireTypesIsSelfContained) {
  const mcap::IdlModel model(ReadText("idl/hfv.idl"));
  ASSERT_GE(model.structs().size(), 20u);
  ASSERT_GE(model.consts().size(), 20u);
  for (const auto& s : model.structs()) {
    const std::string schema = model.SchemaFor(s.name);
    // Parses on its own (every type it names is defined in it) and defines the same members.
    const mcap::IdlModel alone(schema);
    const mcap::IdlStruct* again = alone.FindStruct(s.name);
    ASSERT_NE(again, nullptr) << s.name;
    ASSERT_EQ(again->members.size(), s.members.size()) << s.name;
    for (size_t i = 0; i < s.members.size(); ++i) {
      EXPECT_EQ(again->members[i].name, s.members[i].name);
      EXPECT_EQ(again->members[i].type, s.members[i].type);
      EXPECT_EQ(again->members[i].array_size, s.members[i].array_size);
    }
    // The type itself comes last, so that readers taking the last struct as the top level find it.
    EXPECT_EQ(alone.structs().back().name, s.name);
  }
  // Only what is needed: JointState's schema holds MsgHeader but not CameraImage.
  const std::string js = model.SchemaFor("hfv::msg::JointState");
  EXPECT_NE(js.find("struct MsgHeader"), std::string::npos);
  EXPECT_EQ(js.find("struct CameraImage"), std::string::npos);
  EXPECT_EQ(mcap::IdlModel(model.SchemaFor("hfv::msg::RawWrench")).structs().size(), 3u);
  EXPECT_THROW(model.SchemaFor("hfv::msg::Nope"), mcap::IdlError);
}

TEST(OmgIdl, UnsupportedOrBrokenIdlNamesTheLine) {
  try {
    mcap::IdlModel("module m {\nstruct S {\n  string name;\n};\n};\n");
    FAIL() << "a string member was accepted";
  } catch (const mcap::IdlError& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(mcap::IdlModel("module m { struct S { Unknown u; }; };"), mcap::IdlError);
  EXPECT_THROW(mcap::IdlModel("module m { struct S { long a[N]; }; };"), mcap::IdlError);
  EXPECT_THROW(mcap::IdlModel("module m { struct S { long a; };"), mcap::IdlError);
}

TEST(OmgIdl, DecodesHandMadeCdrWithAlignment) {
  const mcap::IdlModel model(
      "module m {\nconst unsigned long N = 2;\nstruct In { char id[4]; double v; };\n"
      "struct S { boolean b; In in; long k[N]; unsigned long long u; };\n};\n");
  // encapsulation CDR_LE, then b (1) pad to 1: id "ab\0\0" (4), pad to 8 -> v at 8, k at 16,20, u at 24.
  std::vector<uint8_t> p = {0, 1, 0, 0};
  std::vector<uint8_t> body(32, 0);
  body[0] = 1;
  body[1] = 'a';
  body[2] = 'b';
  const double v = -2.5;
  std::memcpy(&body[8], &v, 8);
  const int32_t k0 = -7, k1 = 9;
  std::memcpy(&body[16], &k0, 4);
  std::memcpy(&body[20], &k1, 4);
  const uint64_t u = 12345678901234ull;
  std::memcpy(&body[24], &u, 8);
  p.insert(p.end(), body.begin(), body.end());
  const auto f = mcap::DecodeCdr(model, "m::S", p.data(), p.size());
  ASSERT_EQ(f.size(), 6u);
  EXPECT_EQ(f[0].path, "b");
  EXPECT_EQ(f[0].text, "true");
  EXPECT_EQ(f[1].path, "in.id");
  EXPECT_EQ(f[1].text, "ab");
  EXPECT_EQ(f[2].path, "in.v");
  EXPECT_EQ(f[2].number, -2.5);
  EXPECT_EQ(f[3].path, "k[0]");
  EXPECT_EQ(f[3].text, "-7");
  EXPECT_EQ(f[4].text, "9");
  EXPECT_EQ(f[5].text, "12345678901234");
  // One byte short: the error names the field.
  try {
    mcap::DecodeCdr(model, "m::S", p.data(), p.size() - 1);
    FAIL();
  } catch (const mcap::IdlError& e) {
    EXPECT_NE(std::string(e.what()).find("'u'"), std::string::npos) << e.what();
  }
}

}  // namespace
