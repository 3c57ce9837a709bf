// hfv-record, hfv-replay and hfv-monitor against the real hfv-sim over real DDS (docs/METHOD.md §Tests; netns, domains
// 70..74):
// - record: a realtime sim run of 150 ticks is recorded with two snapshot images; the file (read strictly by
//   common/mcap) holds the per-tick topics in order through the last tick, every loss (realtime QoS is best
//   effort) counted by hfv-record as a sequence gap, payloads byte-identical to what a test reader got, the
//   1 kHz joint states with their gaps counted, the snapshot frames (also on foxglove/image as
//   foxglove.RawImage JSON, pixel for pixel), zstd chunks, and the counts hfv-record printed and stored;
// - the official MCAP TypeScript library reads the same file (tests/mcap_js/check_mcap.mjs: CRCs, indexes,
//   schemas, every payload decoded) and counts what common/mcap counts; ctest runs this case as its own test,
//   mcap_official_reader_test, reported SKIPPED (exit 77) when the npm packages are not installed;
// - replay: hfv-replay publishes the recording (reliable lockstep QoS) to a test reader, which receives every
//   recorded message of the chosen topics, in order, byte-identical, no faster than the requested pace;
// - monitor: `echo --once`, `list`, `hz` and `status` against a live sim name what the sim publishes, with
//   its pid.
// Usage: record_replay_test --domain N --sim PATH --record PATH --replay PATH --monitor PATH (ctest passes them).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <hfv/msg/hfvPubSubTypes.h>

#include <fastdds/rtps/common/SerializedPayload.h>

#include <algorithm>
#include <cinttypes>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "child_process.hpp"
#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "mcap/mcap.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using hfv::testing::ChildProcess;
using namespace std::chrono_literals;

int g_domain = 70;
constexpr uint64_t kTicks = 150;  // realtime sim run: 5 s
std::string g_sim, g_record, g_replay, g_monitor;

std::string Temp(const std::string& name) { return "/tmp/hfv_record_test_" + std::to_string(getpid()) + "_" + name; }

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

template <class PST>
std::vector<uint8_t> Serialize(typename PST::type& m) {
  PST type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&m)());
  type.serialize(&m, &payload);
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

template <class PST>
std::vector<typename PST::type> Drain(hfv::dds::Reader<PST>& r) {
  std::vector<typename PST::type> out;
  typename PST::type m;
  while (r.Pop(m)) out.push_back(m);
  return out;
}

hfv::dds::ParticipantOptions Options(const std::string& clock, int domain) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = domain;
  o.clock_mode = clock;
  o.name = "record_replay_test";
  return o;
}

/// What the test itself sees of a run (or a replay).
struct Rig {
  Rig(const std::string& clock, int domain)
      : participant(Options(clock, domain)),
        clock_r(participant, topics::kClock, 1 << 14),
        wrench(participant, topics::kRawWrench, 1 << 14),
        truth(participant, topics::kGroundTruth, 1 << 14),
        js(participant, topics::kMeasuredJs, 1 << 16),
        heartbeat(participant, topics::kHeartbeat, 1 << 12) {}
  hfv::dds::Participant participant;
  hfv::dds::Reader<msg::ClockPubSubType> clock_r;
  hfv::dds::Reader<msg::RawWrenchPubSubType> wrench;
  hfv::dds::Reader<msg::GroundTruthPubSubType> truth;
  hfv::dds::Reader<msg::JointStatePubSubType> js;
  hfv::dds::Reader<msg::HeartbeatPubSubType> heartbeat;
};

struct Recording {
  std::map<std::string, std::vector<hfv::mcap::Message>> by_topic;
  hfv::mcap::ReadSummary summary;
};

Recording Load(const std::string& path) {
  Recording r;
  hfv::mcap::ReadFile(path, {}, [&](const hfv::mcap::Message& m, const hfv::mcap::Channel& c) {
    r.by_topic[c.topic].push_back(m);
  });
  r.summary = hfv::mcap::ReadFile(path, {}, nullptr);
  return r;
}

/// "topic type messages gaps" rows of hfv-record's stdout: topic -> (messages, gaps or "-").
std::map<std::string, std::pair<uint64_t, std::string>> PrintedCounts(const std::string& out) {
  std::map<std::string, std::pair<uint64_t, std::string>> counts;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string topic, type, gaps;
    uint64_t n = 0;
    if (ls >> topic >> type >> n >> gaps && type.rfind("hfv::msg::", 0) == 0) counts[topic] = {n, gaps};
  }
  return counts;
}

/// RFC 4648 base64 (padded) to bytes; empty on a character outside the alphabet.
std::vector<uint8_t> FromBase64(const std::string& text) {
  std::vector<uint8_t> out;
  uint32_t acc = 0;
  int bits = 0;
  for (char ch : text) {
    int v = -1;
    if (ch >= 'A' && ch <= 'Z') v = ch - 'A';
    if (ch >= 'a' && ch <= 'z') v = ch - 'a' + 26;
    if (ch >= '0' && ch <= '9') v = ch - '0' + 52;
    if (ch == '+') v = 62;
    if (ch == '/') v = 63;
    if (ch == '=') break;
    if (v < 0) return {};
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<uint8_t>(acc >> bits));
    }
  }
  return out;
}

uint64_t SeqOf(const hfv::mcap::Message& m) {
  uint64_t t = 0;
  for (int i = 0; i < 8; ++i) t |= static_cast<uint64_t>(m.data[4 + 16 + i]) << (8 * i);
  return t;
}

uint64_t TickOf(const hfv::mcap::Message& m) {
  // header.tick: after the 4-byte encapsulation and the 8-byte stamp (plain CDR, little endian)
  uint64_t t = 0;
  for (int i = 0; i < 8; ++i) t |= static_cast<uint64_t>(m.data[4 + 8 + i]) << (8 * i);
  return t;
}

class RecordReplay : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    file_ = Temp("run.mcap");
    record_out_ = Temp("record.out");
    std::remove(file_.c_str());
    std::remove(record_out_.c_str());
    rig_ = std::make_unique<Rig>("realtime", g_domain);
    {
      ChildProcess record({g_record, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain),
                           "--clock", "realtime", "--out", file_, "--snapshot-ticks", "0,90", "--chunk-ms", "200",
                           "--image-schema", "hfv,foxglove"},
                          record_out_);
      // Ready once its heartbeat (published after every tap exists) is seen.
      msg::Heartbeat hb;
      ASSERT_TRUE(rig_->heartbeat.PopUntil(
          hb, [](const msg::Heartbeat& m) { return std::string(m.service().data()) == "record"; }, 20000ms))
          << ReadText(record_out_);
      ChildProcess sim({g_sim, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain), "--clock",
                        "realtime", "--max-ticks", std::to_string(kTicks)});
      sim_exit_ = sim.Wait(30000ms);
      std::this_thread::sleep_for(500ms);
      record.Signal(SIGINT);
      record_exit_ = record.Wait(15000ms);
    }
    std::this_thread::sleep_for(100ms);
    seen_clock_ = Drain(rig_->clock_r);
    seen_wrench_ = Drain(rig_->wrench);
    seen_truth_ = Drain(rig_->truth);
    seen_js_ = Drain(rig_->js);
    rig_.reset();
  }
  static void TearDownTestSuite() {
    std::remove(file_.c_str());
    std::remove(record_out_.c_str());
  }

  static std::string file_, record_out_;
  static int sim_exit_, record_exit_;
  static std::unique_ptr<Rig> rig_;
  static std::vector<msg::Clock> seen_clock_;
  static std::vector<msg::RawWrench> seen_wrench_;
  static std::vector<msg::GroundTruth> seen_truth_;
  static std::vector<msg::JointState> seen_js_;
};
std::string RecordReplay::file_, RecordReplay::record_out_;
int RecordReplay::sim_exit_ = -1, RecordReplay::record_exit_ = -1;
std::unique_ptr<Rig> RecordReplay::rig_;
std::vector<msg::Clock> RecordReplay::seen_clock_;
std::vector<msg::RawWrench> RecordReplay::seen_wrench_;
std::vector<msg::GroundTruth> RecordReplay::seen_truth_;
std::vector<msg::JointState> RecordReplay::seen_js_;

/// A per-tick topic in the recording: increasing ticks up to the last one, every missing tick counted by
/// hfv-record as a sequence gap (realtime sensor and status QoS are best effort, so a loaded machine may drop
/// a sample: that is counted, not hidden), and every tick that the test reader also got has the same bytes.
template <class PST>
void ExpectSameTicks(const Recording& rec, const std::map<std::string, std::pair<uint64_t, std::string>>& printed,
                     const std::string& topic, std::vector<typename PST::type> seen) {
  SCOPED_TRACE(topic);
  const auto& msgs = rec.by_topic.at(topic);
  ASSERT_FALSE(msgs.empty());
  const uint64_t first = TickOf(msgs.front());
  // Realtime: the sim publishes from its first tick, before discovery has matched anyone (0.1 s on an idle
  // machine, about 1 s on a loaded one): the recording starts where the recorder matched.
  EXPECT_LE(first, kTicks - 60) << "the recorder matched the sim late";
  EXPECT_GE(TickOf(msgs.back()), kTicks - 2);
  uint64_t missing = 0;
  for (size_t i = 1; i < msgs.size(); ++i) {
    ASSERT_GT(TickOf(msgs[i]), TickOf(msgs[i - 1])) << "out of order or duplicated";
    missing += TickOf(msgs[i]) - TickOf(msgs[i - 1]) - 1;
  }
  EXPECT_EQ(printed.at(topic).second, std::to_string(missing)) << "hfv-record's gap count";
  EXPECT_LE(missing, (kTicks - first) / 10) << "more than 10 % of the ticks lost";
  std::map<uint64_t, std::vector<uint8_t>> seen_by_tick;
  for (auto& m : seen) seen_by_tick[m.header().tick()] = Serialize<PST>(m);
  size_t compared = 0;
  for (const auto& m : msgs) {
    auto it = seen_by_tick.find(TickOf(m));
    if (it == seen_by_tick.end()) continue;
    EXPECT_EQ(m.data, it->second) << "tick " << TickOf(m) << ": recorded payload differs from the sample";
    ++compared;
  }
  if (!seen.empty()) {
    EXPECT_GE(compared, 30u) << "the two readers share too few ticks to compare";
  }
}

TEST_F(RecordReplay, RecordingHoldsWhatTheTestReaderSaw) {
  ASSERT_EQ(sim_exit_, 0);
  ASSERT_EQ(record_exit_, 0) << ReadText(record_out_);
  const Recording rec = Load(file_);
  EXPECT_TRUE(rec.summary.complete);
  const auto printed = PrintedCounts(ReadText(record_out_));
  ExpectSameTicks<msg::ClockPubSubType>(rec, printed, topics::kClock, seen_clock_);
  ExpectSameTicks<msg::RawWrenchPubSubType>(rec, printed, topics::kRawWrench, seen_wrench_);
  ExpectSameTicks<msg::GroundTruthPubSubType>(rec, printed, topics::kGroundTruth, seen_truth_);
  ExpectSameTicks<msg::CartesianPosePubSubType>(rec, printed, topics::kMeasuredCp, {});
  ExpectSameTicks<msg::SimStatusPubSubType>(rec, printed, topics::kSimStatus, {});
  // The ECM's state, per tick: recorded with the IDL schema of its type.
  ExpectSameTicks<msg::JointStatePubSubType>(rec, printed, topics::kEcmMeasuredJs, {});
  ExpectSameTicks<msg::CartesianPosePubSubType>(rec, printed, topics::kEcmMeasuredCp, {});
  int ecm_channels = 0;
  for (const auto& [id, channel] : rec.summary.channels) {
    if (channel.topic != topics::kEcmMeasuredJs && channel.topic != topics::kEcmMeasuredCp) continue;
    ++ecm_channels;
    const auto& schema = rec.summary.schemas.at(channel.schema_id);
    const bool js = channel.topic == topics::kEcmMeasuredJs;
    EXPECT_EQ(schema.name, js ? "hfv::msg::JointState" : "hfv::msg::CartesianPose");
    EXPECT_EQ(schema.encoding, "omgidl");
    EXPECT_NE(schema.data.find(js ? "struct JointState" : "struct CartesianPose"), std::string::npos);
  }
  EXPECT_EQ(ecm_channels, 2);
  // 1 kHz best-effort joint states (realtime sensor QoS): losses are possible on a loaded machine and are not
  // asserted away; what is asserted is that most arrived, in order, and that hfv-record counted every gap.
  const auto& js = rec.by_topic.at(topics::kMeasuredJs);
  uint64_t gaps = 0;
  for (size_t i = 1; i < js.size(); ++i) {
    ASSERT_GT(SeqOf(js[i]), SeqOf(js[i - 1]));
    gaps += SeqOf(js[i]) - SeqOf(js[i - 1]) - 1;
  }
  std::printf("[record] joint states: recorded %zu (%" PRIu64 " sequence gaps), test reader %zu (best effort, 1 kHz)\n",
              js.size(), gaps, seen_js_.size());
  EXPECT_GT(js.size(), 2000u);
  // Images: only the two snapshots, at or after ticks 0 and 90.
  const auto& images = rec.by_topic.at(topics::kImage);
  ASSERT_EQ(images.size(), 2u);
  // (images[0] is the first frame the recorder got; discovery decides which)
  EXPECT_GE(TickOf(images[1]), 90u);
  EXPECT_LE(TickOf(images[1]), 92u);
  EXPECT_EQ(images[0].data.size(), 4u + 8 + 8 + 8 + 16 + 16 + 921600);  // header, 4 x ulong, the pixel array
  // --image-schema hfv,foxglove: the same two frames on foxglove/image as foxglove.RawImage (JSON), pixel for
  // pixel, with the CDR frame's sequence and publish time.
  ASSERT_EQ(rec.by_topic.count("foxglove/image"), 1u);
  const auto& fox = rec.by_topic.at("foxglove/image");
  ASSERT_EQ(fox.size(), images.size());
  for (size_t i = 0; i < fox.size(); ++i) {
    const auto j = nlohmann::json::parse(fox[i].data.begin(), fox[i].data.end());
    EXPECT_EQ(j.at("width"), 640);
    EXPECT_EQ(j.at("height"), 480);
    EXPECT_EQ(j.at("step"), 1920);
    EXPECT_EQ(j.at("encoding"), "rgb8");
    EXPECT_EQ(j.at("frame_id"), "C");
    const uint64_t stamp = j.at("timestamp").at("sec").get<uint64_t>() * 1000000000ull +
                           j.at("timestamp").at("nsec").get<uint64_t>();
    EXPECT_EQ(stamp, images[i].publish_time);
    EXPECT_EQ(fox[i].publish_time, images[i].publish_time);
    EXPECT_EQ(fox[i].sequence, images[i].sequence);
    const std::vector<uint8_t> pixels = FromBase64(j.at("data").get<std::string>());
    ASSERT_EQ(pixels.size(), 921600u);
    EXPECT_TRUE(std::equal(pixels.begin(), pixels.end(), images[i].data.begin() + 4 + 40 + 16)) << "frame " << i;
  }
  for (const auto& m : rec.summary.channels) {
    if (m.second.topic == "foxglove/image") {
      EXPECT_EQ(rec.summary.schemas.at(m.second.schema_id).name, "foxglove.RawImage");
      EXPECT_EQ(rec.summary.schemas.at(m.second.schema_id).encoding, "jsonschema");
      EXPECT_EQ(m.second.message_encoding, "json");
    }
  }
  // Chunks are zstd by default; hfv-record prints the ratio it got.
  size_t zstd_chunks = 0;
  uint64_t stored = 0, raw = 0;
  for (const auto& ci : rec.summary.chunk_indexes) {
    zstd_chunks += ci.compression == "zstd" ? 1 : 0;
    stored += ci.compressed_size;
    raw += ci.uncompressed_size;
  }
  EXPECT_GT(zstd_chunks, rec.summary.chunks / 2);
  EXPECT_LT(stored, raw);
  EXPECT_NE(ReadText(record_out_).find("(zstd, ratio "), std::string::npos);
  std::printf("[record] chunks: %zu of %" PRIu64 " zstd, %" PRIu64 " bytes of records stored in %" PRIu64 "\n",
              zstd_chunks, rec.summary.chunks, raw, stored);
  // The recorder's own heartbeat is not part of the run; the sim's is: one at least every 100 ms of ticking (the
  // rule of common/service/heartbeat.hpp, rounded up to the 33 ms tick), so at least 25 over the 5 s run.
  std::map<std::string, size_t> beats;
  for (const auto& m : rec.by_topic.at(topics::kHeartbeat)) {
    // Heartbeat.service: after the encapsulation (4 bytes) and the header (stamp, tick, seq, frame_id[16]).
    const size_t at = 4 + 8 + 8 + 8 + 16;
    ASSERT_GE(m.data.size(), at + 24);
    beats[std::string(reinterpret_cast<const char*>(m.data.data() + at))]++;
  }
  EXPECT_GE(beats["sim"], 25u);
  EXPECT_EQ(beats.count("record"), 0u);
  // hfv-record's printed table and its end metadata agree with the file.
  EXPECT_EQ(printed.size(), 25u) << ReadText(record_out_);
  std::map<std::string, std::string> end;
  for (const auto& m : rec.summary.metadata) {
    if (m.name == "hfv.recording.end") end = m.entries;
  }
  EXPECT_EQ(printed.at(topics::kMeasuredJs).second, std::to_string(gaps));
  EXPECT_EQ(end.at(std::string(topics::kMeasuredJs) + ".seq_gaps"), std::to_string(gaps));
  EXPECT_EQ(printed.at(topics::kImage).second, "-");  // snapshots: gaps by design
  for (const auto& [topic, n] : printed) {
    const size_t in_file = rec.by_topic.count(topic) ? rec.by_topic.at(topic).size() : 0;
    EXPECT_EQ(n.first, in_file) << topic;
    EXPECT_EQ(end.at(topic + ".messages"), std::to_string(in_file)) << topic;
  }
  std::printf("[record] %" PRIu64 " messages in %" PRIu64 " chunks\n", rec.summary.messages, rec.summary.chunks);
  EXPECT_GE(rec.summary.chunks, 10u);  // --chunk-ms 200 over > 5 s
}

TEST_F(RecordReplay, TheOfficialMcapLibraryReadsTheRecording) {
  ASSERT_EQ(record_exit_, 0);
  const Recording rec = Load(file_);
  const std::string expected = Temp("expected.json");
  {
    std::ofstream f(expected);
    f << "{";
    bool first = true;
    for (const auto& [id, c] : rec.summary.channels) {
      const auto it = rec.summary.messages_per_channel.find(id);
      f << (first ? "" : ",") << "\"" << c.topic << "\":" << (it == rec.summary.messages_per_channel.end() ? 0 : it->second);
      first = false;
    }
    f << "}";
  }
  const std::string log = Temp("js.log");
  const std::string cmd = "tests/mcap_js/check.sh " + file_ + " " + expected + " > " + log + " 2>&1";
  const int status = std::system(cmd.c_str());
  const int rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  const std::string out = ReadText(log);
  std::printf("%s", out.c_str());
  std::remove(expected.c_str());
  std::remove(log.c_str());
  if (rc == 77) GTEST_SKIP() << "the official MCAP library is not installed: " << out;
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find(" 0 failed"), std::string::npos);
  EXPECT_NE(out.find("ok    data section CRC"), std::string::npos);
}

TEST_F(RecordReplay, ReplayPublishesEveryRecordedMessageByteIdentical) {
  ASSERT_EQ(record_exit_, 0);
  const Recording rec = Load(file_);
  const int domain = g_domain + 1;
  Rig rig("lockstep", domain);  // reliable QoS: nothing may be lost
  const std::string out = Temp("replay.out");
  const double rate = 4.0;
  const auto t0 = std::chrono::steady_clock::now();
  ChildProcess replay({g_replay, "--in", file_, "--domain", std::to_string(domain), "--clock", "lockstep", "--rate",
                       "4", "--wait-match", "10", "--topics",
                       std::string(topics::kClock) + "," + topics::kRawWrench + "," + topics::kGroundTruth + "," +
                           topics::kMeasuredJs},
                      out);
  ASSERT_EQ(replay.Wait(60000ms), 0) << ReadText(out);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::this_thread::sleep_for(200ms);
  auto check = [&](const std::string& topic, auto seen, auto serialize) {
    SCOPED_TRACE(topic);
    const auto& msgs = rec.by_topic.at(topic);
    ASSERT_EQ(seen.size(), msgs.size());
    for (size_t i = 0; i < msgs.size(); ++i) EXPECT_EQ(serialize(seen[i]), msgs[i].data) << i;
  };
  check(topics::kClock, Drain(rig.clock_r), [](auto& m) { return Serialize<msg::ClockPubSubType>(m); });
  check(topics::kRawWrench, Drain(rig.wrench), [](auto& m) { return Serialize<msg::RawWrenchPubSubType>(m); });
  check(topics::kGroundTruth, Drain(rig.truth), [](auto& m) { return Serialize<msg::GroundTruthPubSubType>(m); });
  check(topics::kMeasuredJs, Drain(rig.js), [](auto& m) { return Serialize<msg::JointStatePubSubType>(m); });
  // Paced: the recorded span of publish times at 4x, not faster.
  const auto& clock = rec.by_topic.at(topics::kClock);
  const double span = static_cast<double>(clock.back().publish_time - clock.front().publish_time) * 1e-9;
  std::printf("[replay] recorded span %.3f s, replay at %.0fx took %.3f s (incl. discovery)\n", span, rate, wall);
  EXPECT_GE(wall, 0.9 * span / rate);
  std::remove(out.c_str());
}

// hfv-record never truncates a recording: started again on the same --out (a restart by the process manager), it
// leaves the earlier file byte for byte and writes run.1.mcap, then run.2.mcap, beside it.
TEST(Record, ARestartedRecorderWritesANewFileBesideTheExistingOne) {
  const std::string dir = Temp("restart_dir");
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string out = dir + "/run.mcap";
  const std::string earlier = "an earlier recording: these bytes must survive";
  std::ofstream(out, std::ios::binary) << earlier;
  for (int n = 1; n <= 2; ++n) {
    const std::string log = dir + "/record." + std::to_string(n) + ".log";
    ChildProcess record({g_record, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain + 3),
                         "--clock", "realtime", "--out", out, "--duration", "0.5"},
                        log);
    ASSERT_EQ(record.Wait(20000ms), 0) << ReadText(log);
    const std::string beside = dir + "/run." + std::to_string(n) + ".mcap";
    EXPECT_NE(ReadText(log).find("writing " + beside + " beside it"), std::string::npos) << ReadText(log);
    const std::string bytes = ReadText(beside);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89MCAP0\r\n", 8)) << beside << " is not an MCAP file";
  }
  EXPECT_EQ(ReadText(out), earlier) << "the existing recording was overwritten";
  std::filesystem::remove_all(dir);
}

TEST(Monitor, EchoListHzAndStatusAgainstALiveSim) {
  const int domain = g_domain + 2;
  const std::string d = std::to_string(domain);
  ChildProcess sim({g_sim, "--config", "configs/default.pbtxt", "--domain", d, "--clock", "realtime", "--max-ticks",
                    "900"});
  const std::string pid = std::to_string(sim.pid());
  auto run = [&](const std::vector<std::string>& args, const std::string& name) {
    const std::string out = Temp(name);
    std::remove(out.c_str());
    std::vector<std::string> argv = {g_monitor, "--domain", d};
    argv.insert(argv.end(), args.begin(), args.end());
    ChildProcess mon(argv, out);
    EXPECT_EQ(mon.Wait(30000ms), 0) << name << ": " << ReadText(out);
    const std::string text = ReadText(out);
    std::remove(out.c_str());
    return text;
  };
  const std::string echo = run({"echo", "hfv/clock", "--once", "--duration", "20"}, "echo");
  EXPECT_NE(echo.find("--- hfv/clock (hfv::msg::Clock)"), std::string::npos) << echo;
  EXPECT_NE(echo.find("header.tick: "), std::string::npos) << echo;
  EXPECT_NE(echo.find("mode: 1\n"), std::string::npos) << echo;  // CLOCK_MODE_REALTIME
  EXPECT_NE(echo.find("steps_per_tick: 33\n"), std::string::npos) << echo;
  EXPECT_EQ(echo.find("--- hfv/clock", echo.find("--- hfv/clock") + 1), std::string::npos) << "--once printed more";

  const std::string csv = run({"echo", "PSM1/measured_js", "--csv", "--count", "3", "--duration", "20"}, "csv");
  std::istringstream lines(csv);
  std::string header, row;
  std::getline(lines, header);
  EXPECT_EQ(header.rfind("recv_steady_ns,header.stamp_ns,header.tick,header.seq,header.frame_id,position[0]", 0), 0u)
      << header;
  int rows = 0;
  while (std::getline(lines, row)) rows += std::count(row.begin(), row.end(), ',') ==
                                               std::count(header.begin(), header.end(), ',');
  EXPECT_EQ(rows, 3);

  const std::string list = run({"list", "--duration", "2.5"}, "list");
  EXPECT_NE(list.find("hfv-sim(pid " + pid + ")"), std::string::npos) << list;
  std::istringstream ll(list);
  std::string line;
  bool clock_line = false, servo_line = false;
  while (std::getline(ll, line)) {
    if (line.find("hfv/clock ") != std::string::npos) {
      clock_line = line.find("hfv::msg::Clock") != std::string::npos &&
                   line.find("writers: hfv-sim(pid " + pid + ")") != std::string::npos;
    }
    if (line.find("PSM1/servo_jp ") != std::string::npos) {
      servo_line = line.find("readers: hfv-sim(pid " + pid + ")") != std::string::npos;
    }
  }
  EXPECT_TRUE(clock_line) << list;
  EXPECT_TRUE(servo_line) << list;

  const std::string hz = run({"hz", "hfv/clock", "--duration", "2"}, "hz");
  EXPECT_NE(hz.find("final hfv/clock: rate "), std::string::npos) << hz;
  std::printf("%s", hz.substr(hz.find("final")).c_str());

  const std::string status = run({"status", "--count", "4", "--period-ms", "700", "--plain"}, "status");
  EXPECT_NE(status.find("sim: tick "), std::string::npos) << status;
  EXPECT_NE(status.find("  sim          "), std::string::npos) << status;
  EXPECT_NE(status.find("pid " + pid), std::string::npos) << status;
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(
          argc, argv, &g_domain,
          {{"--sim", &g_sim}, {"--record", &g_record}, {"--replay", &g_replay}, {"--monitor", &g_monitor}},
          "record_replay_test --domain N --sim PATH --record PATH --replay PATH --monitor PATH")) {
    return 2;
  }
  const int rc = RUN_ALL_TESTS();
  // ctest's SKIP_RETURN_CODE: every test that ran was skipped (the official reader's check without its packages).
  const auto* unit = ::testing::UnitTest::GetInstance();
  if (rc == 0 && unit->skipped_test_count() > 0 && unit->successful_test_count() == 0) return 77;
  return rc;
}
