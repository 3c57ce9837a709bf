#include "record/recorder.hpp"

#include <hfv/msg/hfvPubSubTypes.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>

#include "dds/decode.hpp"
#include "dds/participant.hpp"
#include "foxglove/foxglove_json.hpp"
#include "mcap/mcap.hpp"
#include "mcap/omgidl.hpp"
#include "service/heartbeat.hpp"
#include "service/log.hpp"
#include "service/service.hpp"
#include "wire/wire.hpp"

namespace hfv::record {

namespace {

namespace msg = hfv::msg;
using wire::AllTopics;
using wire::FindTopic;
using wire::MakeTap;
using wire::RawSample;
using wire::SampleHandler;
using wire::SteadyNowNs;
using wire::Tap;
using wire::TickFilter;
using wire::TopicSpec;
using wire::WallNowNs;
using wire::WireIdl;

constexpr int kDepth = 1024;      // history of a non-image tap
constexpr int kImageDepth = 4;

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

double ParseNumber(const std::string& flag, const std::string& value, double min) {
  char* end = nullptr;
  const double v = std::strtod(value.c_str(), &end);
  if (end == value.c_str() || *end != '\0' || !(v >= min)) {
    throw std::invalid_argument(flag + " '" + value + "': expected a number >= " + std::to_string(min));
  }
  return v;
}

struct ChannelState {
  const TopicSpec* spec = nullptr;
  uint16_t channel_id = 0;
  uint64_t written = 0;
  uint64_t seq_gaps = 0;                  // samples missing between consecutive seqs of one writer
  std::map<uint64_t, uint64_t> last_seq;  // writer -> last seq
  bool filtered = false;                  // snapshots only: gaps are by design, not counted
  bool write_cdr = true;                  // the topic's own channel (false: images on foxglove/image only)
  int foxglove_channel = -1;              // images: the foxglove.RawImage channel, or -1
  uint64_t foxglove_written = 0;
};

}  // namespace

RecordOptions ParseRecordOptions(const std::vector<std::string>& extra) {
  RecordOptions o;
  for (size_t i = 0; i + 1 < extra.size(); i += 2) {
    const std::string& k = extra[i];
    const std::string& v = extra[i + 1];
    if (k == "--out") {
      o.out_path = v;
    } else if (k == "--topics") {
      o.topics = SplitList(v);
      for (const auto& t : o.topics) {
        if (FindTopic(t) == nullptr) throw std::invalid_argument("--topics: '" + t + "' is not an hfv topic");
      }
    } else if (k == "--images") {
      if (v != "on" && v != "off") throw std::invalid_argument("--images '" + v + "': expected on or off");
      o.images = v == "on";
    } else if (k == "--snapshot-ticks") {
      for (const auto& t : SplitList(v)) o.snapshot_ticks.push_back(static_cast<uint64_t>(ParseNumber(k, t, 0)));
      std::sort(o.snapshot_ticks.begin(), o.snapshot_ticks.end());
    } else if (k == "--snapshot-events") {
      for (const auto& e : SplitList(v)) {
        if (e == "touchdown") {
          o.snapshot_touchdown = true;
        } else if (e == "done") {
          o.snapshot_done = true;
        } else {
          throw std::invalid_argument("--snapshot-events: '" + e + "': expected touchdown and/or done");
        }
      }
    } else if (k == "--duration") {
      o.duration_s = ParseNumber(k, v, 0);
    } else if (k == "--chunk-kb") {
      o.chunk_bytes = static_cast<size_t>(ParseNumber(k, v, 1) * 1024);
    } else if (k == "--chunk-ms") {
      o.chunk_ms = static_cast<int>(ParseNumber(k, v, 1));
    } else if (k == "--compression") {
      if (v != "zstd" && v != "none") throw std::invalid_argument("--compression '" + v + "': expected zstd or none");
      o.compression = v == "zstd" ? "zstd" : "";
    } else if (k == "--image-schema") {
      o.image_hfv = o.image_foxglove = false;
      for (const auto& e : SplitList(v)) {
        if (e == "hfv") {
          o.image_hfv = true;
        } else if (e == "foxglove") {
          o.image_foxglove = true;
        } else {
          throw std::invalid_argument("--image-schema: '" + e + "': expected hfv and/or foxglove");
        }
      }
      if (!o.image_hfv && !o.image_foxglove) throw std::invalid_argument("--image-schema: empty list");
    }
  }
  if (o.out_path.empty()) throw std::invalid_argument("--out FILE.mcap is required");
  return o;
}

std::string ClaimOutputPath(const std::string& path) {
  // "<stem><ext>" -> "<stem>.<n><ext>" for n = 1, 2, ...: the first name that does not exist, created empty with
  // O_EXCL so that two recorders never share one.
  const size_t slash = path.rfind('/');
  const size_t dot = path.rfind('.');
  const bool has_ext = dot != std::string::npos && (slash == std::string::npos || dot > slash + 1);
  const std::string stem = has_ext ? path.substr(0, dot) : path;
  const std::string ext = has_ext ? path.substr(dot) : "";
  for (int n = 0; n < 10000; ++n) {
    const std::string candidate = n == 0 ? path : stem + "." + std::to_string(n) + ext;
    const int fd = ::open(candidate.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      ::close(fd);
      return candidate;
    }
    if (errno != EEXIST) {
      throw std::runtime_error("cannot create the recording '" + candidate + "': " + std::strerror(errno));
    }
  }
  throw std::runtime_error("no free name for a recording beside '" + path + "' (tried " + stem + ".1" + ext +
                           " .. .9999)");
}

namespace {

/// One recording from start to stop (RunRecord): listener threads push samples into a queue, the thread that
/// called Run() writes them. Run() once.
class Recorder {
 public:
  Recorder(const service::Startup& startup, const RecordOptions& requested)
      : startup_(startup), requested_(requested), options_(requested) {}

  int Run();

 private:
  void ClaimPath();
  void ChooseTopics();
  /// Opens the file and writes the "hfv.recording" metadata, one schema per wire type and the channels.
  void OpenWriter();
  void WriteStartMetadata();
  /// One channel per topic (and foxglove/image), each wire type's schema cut from `idl` once.
  void AddChannels(const mcap::IdlModel& idl);
  void StartTaps();
  /// Lockstep: reports STARTING until the streams the sim's tick 0 depends on have writers here.
  void AwaitLockstepWriters();
  void RecordUntilStopped();
  /// Writes every queued sample (this thread).
  void Drain();
  void WriteSample(const RawSample& s);
  void WriteEndMetadata();
  void PrintSummary(double secs) const;

  // Listener threads.
  void Push(RawSample&& s);
  /// The task-state listener: arms a snapshot on a touchdown or done event (--snapshot-events).
  void WatchTask(const RawSample& s);
  /// The image listener's filter when only snapshots are kept: the first frame at or after each snapshot tick,
  /// and the first frame after an armed event.
  bool KeepFrame(uint64_t tick);

  const service::Startup& startup_;
  const RecordOptions& requested_;
  RecordOptions options_;  // out_path: the file claimed
  std::vector<const TopicSpec*> specs_;
  std::unique_ptr<mcap::Writer> writer_;
  std::vector<ChannelState> channels_;  // one per spec, indexed by tap id
  uint64_t written_ = 0;
  std::unique_ptr<msg::CameraImage> image_scratch_;  // this thread only
  std::chrono::steady_clock::time_point start_, last_heartbeat_;

  std::mutex queue_mutex_;
  std::vector<RawSample> queue_, batch_;

  size_t next_snapshot_ = 0;  // image listener only
  // Snapshot events: the task-state listener arms, the image listener takes the next frame. In lockstep the
  // task state of tick n is published before the sim renders tick n + 1, so that frame shows the event.
  std::atomic<bool> snapshot_armed_{false};
  std::mutex task_mutex_;
  bool have_task_ = false;
  msg::TaskState last_task_;

  // Declared last: destroyed first, so that no listener runs on a recorder that is being destroyed.
  std::unique_ptr<dds::Participant> participant_;
  std::vector<std::unique_ptr<Tap>> taps_;
  std::unique_ptr<service::HeartbeatPublisher> heartbeat_;
};

int Recorder::Run() {
  ClaimPath();
  const dds::ParticipantOptions po = service::ParticipantOptionsFor(startup_, "hfv-record");
  ChooseTopics();
  OpenWriter();
  participant_ = std::make_unique<dds::Participant>(po);
  StartTaps();
  heartbeat_ = std::make_unique<service::HeartbeatPublisher>(*participant_, "record");

  const std::string what = "recording " + std::to_string(specs_.size()) + " topics (" + startup_.clock_mode +
                           " clock, domain " + std::to_string(startup_.domain_id) + ") into " + options_.out_path;
  if (service::InProcess()) {
    service::Log(service::LogLevel::kInfo, "hfv-record", what);
  } else {
    std::fprintf(stderr, "hfv-record: %s\n", what.c_str());
  }
  start_ = std::chrono::steady_clock::now();
  last_heartbeat_ = start_ - std::chrono::seconds(2);
  if (startup_.clock_mode == "lockstep") AwaitLockstepWriters();
  RecordUntilStopped();
  taps_.clear();  // no more samples
  Drain();

  WriteEndMetadata();
  writer_->Close();
  PrintSummary(std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  return 0;
}

void Recorder::ClaimPath() {
  options_.out_path = ClaimOutputPath(requested_.out_path);
  if (options_.out_path != requested_.out_path) {
    std::fprintf(stderr, "hfv-record: %s exists (an earlier recording, left untouched): writing %s beside it\n",
                 requested_.out_path.c_str(), options_.out_path.c_str());
  }
}

void Recorder::ChooseTopics() {
  for (const auto& s : AllTopics()) {
    const bool chosen = options_.topics.empty() ||
                        std::find(options_.topics.begin(), options_.topics.end(), s.topic) != options_.topics.end();
    if (!chosen) continue;
    if (s.topic == dds::topics::kImage && !options_.images && options_.snapshot_ticks.empty() &&
        !options_.snapshot_touchdown && !options_.snapshot_done) {
      continue;
    }
    specs_.push_back(&s);
  }
}

void Recorder::OpenWriter() {
  mcap::WriterOptions wo;
  wo.profile = "x-hfv";
  wo.library = "hfv-record 0.1";
  wo.chunk_size_bytes = options_.chunk_bytes;
  wo.compression = options_.compression;
  writer_ = std::make_unique<mcap::Writer>(options_.out_path, wo);
  const mcap::IdlModel idl(WireIdl());
  WriteStartMetadata();
  AddChannels(idl);
}

void Recorder::WriteStartMetadata() {
  std::string topic_list;
  for (const auto* s : specs_) topic_list += (topic_list.empty() ? "" : ",") + s->topic;
  std::string snapshot_list, event_list;
  for (uint64_t t : options_.snapshot_ticks) snapshot_list += (snapshot_list.empty() ? "" : ",") + std::to_string(t);
  if (options_.snapshot_touchdown) event_list = "touchdown";
  if (options_.snapshot_done) event_list += event_list.empty() ? "done" : ",done";
  writer_->AddMetadata({"hfv.recording",
                        {{"clock_mode", startup_.clock_mode},
                         {"domain_id", std::to_string(startup_.domain_id)},
                         {"config", startup_.options.config_path},
                         {"topics", topic_list},
                         {"images", options_.images ? "on"
                                                    : (snapshot_list.empty() && event_list.empty() ? "off" : "snapshots")},
                         {"snapshot_ticks", snapshot_list},
                         {"snapshot_events", event_list},
                         {"image_schema", std::string(options_.image_hfv ? "hfv" : "") +
                                              (options_.image_hfv && options_.image_foxglove ? "," : "") +
                                              (options_.image_foxglove ? "foxglove" : "")},
                         {"compression", options_.compression.empty() ? "none" : options_.compression},
                         {"log_time", "CLOCK_MONOTONIC at reception [ns]"},
                         {"publish_time", startup_.clock_mode == "lockstep" ? "header.stamp_ns: sim time [ns]"
                                                                            : "header.stamp_ns: CLOCK_MONOTONIC [ns]"},
                         {"start_wall_ns", std::to_string(WallNowNs())}}});
}

void Recorder::AddChannels(const mcap::IdlModel& idl) {
  std::map<std::string, uint16_t> schema_ids;
  channels_.resize(specs_.size());
  for (size_t i = 0; i < specs_.size(); ++i) {
    const TopicSpec& s = *specs_[i];
    ChannelState& c = channels_[i];
    c.spec = &s;
    const bool image = s.topic == dds::topics::kImage;
    c.write_cdr = !image || options_.image_hfv;
    if (c.write_cdr) {
      auto it = schema_ids.find(s.type_name);
      if (it == schema_ids.end()) {
        it = schema_ids.emplace(s.type_name, writer_->AddSchema(s.type_name, "omgidl", idl.SchemaFor(s.type_name))).first;
      }
      c.channel_id = writer_->AddChannel(
          it->second, s.topic, "cdr", {{"qos_class", dds::QosClassName(s.qos)}, {"clock_mode", startup_.clock_mode}});
    }
    if (image && options_.image_foxglove) {
      const uint16_t schema = writer_->AddSchema(foxglove::kRawImageSchemaName, "jsonschema", foxglove::RawImageSchema());
      c.foxglove_channel = writer_->AddChannel(schema, foxglove::kImageTopic, "json",
                                               {{"source_topic", s.topic}, {"clock_mode", startup_.clock_mode}});
    }
  }
}

void Recorder::Push(RawSample&& s) {
  std::lock_guard<std::mutex> lock(queue_mutex_);
  queue_.push_back(std::move(s));
}

void Recorder::WatchTask(const RawSample& s) {
  msg::TaskState t;
  if (!dds::DeserializeBytes<msg::TaskStatePubSubType>(s.cdr.data(), s.cdr.size(), t)) return;
  std::lock_guard<std::mutex> lock(task_mutex_);
  bool event = false;
  if (options_.snapshot_touchdown && t.phase() == msg::PHASE_CONTACT_DWELL &&
      (!have_task_ || last_task_.phase() != msg::PHASE_CONTACT_DWELL)) {
    event = true;
  }
  for (size_t k = 0; options_.snapshot_done && k < t.spots().size(); ++k) {
    if (t.spots()[k] == msg::SPOT_DONE && (!have_task_ || last_task_.spots()[k] != msg::SPOT_DONE)) event = true;
  }
  if (event) snapshot_armed_ = true;
  last_task_ = t;
  have_task_ = true;
}

bool Recorder::KeepFrame(uint64_t tick) {
  const std::vector<uint64_t>& ticks = options_.snapshot_ticks;
  const bool armed = snapshot_armed_.exchange(false);
  if (next_snapshot_ >= ticks.size() || tick < ticks[next_snapshot_]) return armed;
  while (next_snapshot_ < ticks.size() && ticks[next_snapshot_] <= tick) ++next_snapshot_;
  return true;
}

void Recorder::StartTaps() {
  const bool events = options_.snapshot_touchdown || options_.snapshot_done;
  for (size_t i = 0; i < specs_.size(); ++i) {
    const bool image = specs_[i]->topic == dds::topics::kImage;
    TickFilter filter;
    if (image && !options_.images) filter = [this](uint64_t tick) { return KeepFrame(tick); };
    channels_[i].filtered = static_cast<bool>(filter);
    SampleHandler handler = [this](RawSample&& s) { Push(std::move(s)); };
    if (events && !options_.images && specs_[i]->topic == dds::topics::kTaskState) {
      handler = [this](RawSample&& s) {
        WatchTask(s);
        Push(std::move(s));
      };
    }
    taps_.push_back(MakeTap(*participant_, *specs_[i], i, image ? kImageDepth : kDepth, handler, filter));
  }
}

void Recorder::Drain() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    batch_.swap(queue_);
  }
  for (const RawSample& s : batch_) WriteSample(s);
  batch_.clear();
}

void Recorder::WriteSample(const RawSample& s) {
  ChannelState& c = channels_[s.tap_id];
  auto [it, fresh] = c.last_seq.emplace(s.writer, s.seq);
  if (!fresh && !c.filtered) {
    if (s.seq > it->second + 1) c.seq_gaps += s.seq - it->second - 1;
    it->second = s.seq;
  }
  const uint64_t publish_time = static_cast<uint64_t>(std::max<int64_t>(0, s.stamp_ns));
  if (c.write_cdr) {
    writer_->WriteMessage(c.channel_id, static_cast<uint32_t>(s.seq), static_cast<uint64_t>(s.received_steady_ns),
                          publish_time, s.cdr.data(), s.cdr.size());
    c.written++;
    ++written_;
  }
  if (c.foxglove_channel < 0) return;
  if (!image_scratch_) image_scratch_ = std::make_unique<msg::CameraImage>();
  if (!dds::DeserializeBytes<msg::CameraImagePubSubType>(s.cdr.data(), s.cdr.size(), *image_scratch_)) return;
  const std::string json = foxglove::RawImageJson(*image_scratch_);
  if (json.empty()) return;
  writer_->WriteMessage(static_cast<uint16_t>(c.foxglove_channel), static_cast<uint32_t>(s.seq),
                        static_cast<uint64_t>(s.received_steady_ns), publish_time,
                        reinterpret_cast<const uint8_t*>(json.data()), json.size());
  c.foxglove_written++;
  ++written_;
}

void Recorder::AwaitLockstepWriters() {
  // The sim waits for the services it is told to await (deploy/up adds "record") before tick 0: once the loop's
  // streams have matched writers here, nothing of tick 0 is lost.
  const auto wait_start = std::chrono::steady_clock::now();
  std::string m = wire::MissingLoopWriters(taps_);
  while (!m.empty() && !service::StopRequested() &&
         std::chrono::steady_clock::now() - wait_start < std::chrono::seconds(120)) {
    heartbeat_->Publish(0, SteadyNowNs(), msg::SERVICE_STARTING, msg::HOLD_STARTUP, 0, 0, 0, 0);
    service::SleepUnlessStopped(std::chrono::milliseconds(100));
    Drain();
    m = wire::MissingLoopWriters(taps_);
  }
  if (!m.empty()) std::fprintf(stderr, "hfv-record: starting without writers on: %s\n", m.c_str());
}

void Recorder::RecordUntilStopped() {
  while (!service::StopRequested()) {
    service::SleepUnlessStopped(std::chrono::milliseconds(5));
    Drain();
    if (writer_->OpenChunkAge() >= std::chrono::milliseconds(options_.chunk_ms)) writer_->FlushChunk();
    const auto now = std::chrono::steady_clock::now();
    if (now - last_heartbeat_ >= std::chrono::seconds(1)) {
      heartbeat_->Publish(0, SteadyNowNs(), msg::SERVICE_ACTIVE, 0, written_, 0, 0, 0);
      last_heartbeat_ = now;
    }
    if (options_.duration_s >= 0 && now - start_ >= std::chrono::duration<double>(options_.duration_s)) break;
  }
}

void Recorder::WriteEndMetadata() {
  mcap::Metadata end{"hfv.recording.end", {}};
  end.entries["stop_wall_ns"] = std::to_string(WallNowNs());
  for (const auto& c : channels_) {
    end.entries[c.spec->topic + ".messages"] = std::to_string(c.written);
    if (c.foxglove_channel >= 0) {
      end.entries[std::string(foxglove::kImageTopic) + ".messages"] = std::to_string(c.foxglove_written);
    }
    if (!c.filtered) end.entries[c.spec->topic + ".seq_gaps"] = std::to_string(c.seq_gaps);
  }
  writer_->AddMetadata(end);
}

void Recorder::PrintSummary(double secs) const {
  const mcap::Writer& w = *writer_;
  std::vector<std::string> lines;
  auto line = [&lines](const char* format, auto... args) {
    char buf[512];
    std::snprintf(buf, sizeof buf, format, args...);
    lines.emplace_back(buf);
  };
  line("hfv-record: wrote %s: %" PRIu64 " messages in %u chunks, %" PRIu64 " bytes, %.2f s",
       options_.out_path.c_str(), w.statistics().message_count, w.statistics().chunk_count, w.BytesWritten(), secs);
  line("hfv-record: chunk records %" PRIu64 " bytes, stored %" PRIu64 " bytes (%s, ratio %.2f)",
       w.ChunkBytesUncompressed(), w.ChunkBytesStored(),
       options_.compression.empty() ? "none" : options_.compression.c_str(),
       w.ChunkBytesStored() > 0
           ? static_cast<double>(w.ChunkBytesUncompressed()) / static_cast<double>(w.ChunkBytesStored())
           : 1.0);
  line("%-24s %-28s %10s %9s", "topic", "type", "messages", "seq_gaps");
  for (const auto& c : channels_) {
    if (c.write_cdr) {
      line("%-24s %-28s %10" PRIu64 " %9s", c.spec->topic.c_str(), c.spec->type_name.c_str(), c.written,
           c.filtered ? "-" : std::to_string(c.seq_gaps).c_str());
    }
    if (c.foxglove_channel >= 0) {
      line("%-24s %-28s %10" PRIu64 " %9s", foxglove::kImageTopic, foxglove::kRawImageSchemaName, c.foxglove_written,
           "-");
    }
  }
  // In one process with the other services (hfv-inproc) the table is a log line each, not the run's output.
  for (const auto& l : lines) {
    if (service::InProcess()) {
      service::Log(service::LogLevel::kInfo, "hfv-record", l);
    } else {
      std::printf("%s\n", l.c_str());
    }
  }
  std::fflush(stdout);
}

}  // namespace

int RunRecord(const service::Startup& startup, const RecordOptions& options) {
  return Recorder(startup, options).Run();
}

}  // namespace hfv::record
