#include "record/recorder.hpp"

#include <hfv/msg/hfvPubSubTypes.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <map>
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

int RunRecord(const service::Startup& startup, const RecordOptions& requested) {
  RecordOptions options = requested;
  options.out_path = ClaimOutputPath(requested.out_path);
  if (options.out_path != requested.out_path) {
    std::fprintf(stderr, "hfv-record: %s exists (an earlier recording, left untouched): writing %s beside it\n",
                 requested.out_path.c_str(), options.out_path.c_str());
  }
  const dds::ParticipantOptions po = service::ParticipantOptionsFor(startup, "hfv-record");

  // Topics to record.
  std::vector<const TopicSpec*> specs;
  for (const auto& s : AllTopics()) {
    const bool chosen = options.topics.empty() ||
                        std::find(options.topics.begin(), options.topics.end(), s.topic) != options.topics.end();
    if (!chosen) continue;
    if (s.topic == dds::topics::kImage && !options.images && options.snapshot_ticks.empty() &&
        !options.snapshot_touchdown && !options.snapshot_done) {
      continue;
    }
    specs.push_back(&s);
  }

  mcap::WriterOptions wo;
  wo.profile = "x-hfv";
  wo.library = "hfv-record 0.1";
  wo.chunk_size_bytes = options.chunk_bytes;
  wo.compression = options.compression;
  mcap::Writer writer(options.out_path, wo);
  const mcap::IdlModel idl(WireIdl());

  std::string topic_list;
  for (const auto* s : specs) topic_list += (topic_list.empty() ? "" : ",") + s->topic;
  std::string snapshot_list, event_list;
  for (uint64_t t : options.snapshot_ticks) snapshot_list += (snapshot_list.empty() ? "" : ",") + std::to_string(t);
  if (options.snapshot_touchdown) event_list = "touchdown";
  if (options.snapshot_done) event_list += event_list.empty() ? "done" : ",done";
  writer.AddMetadata({"hfv.recording",
                      {{"clock_mode", startup.clock_mode},
                       {"domain_id", std::to_string(startup.domain_id)},
                       {"config", startup.options.config_path},
                       {"topics", topic_list},
                       {"images", options.images ? "on"
                                                 : (snapshot_list.empty() && event_list.empty() ? "off" : "snapshots")},
                       {"snapshot_ticks", snapshot_list},
                       {"snapshot_events", event_list},
                       {"image_schema", std::string(options.image_hfv ? "hfv" : "") +
                                            (options.image_hfv && options.image_foxglove ? "," : "") +
                                            (options.image_foxglove ? "foxglove" : "")},
                       {"compression", options.compression.empty() ? "none" : options.compression},
                       {"log_time", "CLOCK_MONOTONIC at reception [ns]"},
                       {"publish_time", startup.clock_mode == "lockstep" ? "header.stamp_ns: sim time [ns]"
                                                                         : "header.stamp_ns: CLOCK_MONOTONIC [ns]"},
                       {"start_wall_ns", std::to_string(WallNowNs())}}});

  std::map<std::string, uint16_t> schema_ids;
  std::vector<ChannelState> channels(specs.size());
  for (size_t i = 0; i < specs.size(); ++i) {
    const TopicSpec& s = *specs[i];
    channels[i].spec = &s;
    const bool image = s.topic == dds::topics::kImage;
    channels[i].write_cdr = !image || options.image_hfv;
    if (channels[i].write_cdr) {
      auto it = schema_ids.find(s.type_name);
      if (it == schema_ids.end()) {
        it = schema_ids.emplace(s.type_name, writer.AddSchema(s.type_name, "omgidl", idl.SchemaFor(s.type_name))).first;
      }
      channels[i].channel_id = writer.AddChannel(
          it->second, s.topic, "cdr", {{"qos_class", dds::QosClassName(s.qos)}, {"clock_mode", startup.clock_mode}});
    }
    if (image && options.image_foxglove) {
      const uint16_t schema = writer.AddSchema(foxglove::kRawImageSchemaName, "jsonschema", foxglove::RawImageSchema());
      channels[i].foxglove_channel = writer.AddChannel(schema, foxglove::kImageTopic, "json",
                                                       {{"source_topic", s.topic}, {"clock_mode", startup.clock_mode}});
    }
  }

  // Listener threads push; this thread writes.
  std::mutex queue_mutex;
  std::vector<RawSample> queue, batch;
  auto push = [&](RawSample&& s) {
    std::lock_guard<std::mutex> lock(queue_mutex);
    queue.push_back(std::move(s));
  };

  dds::Participant participant(po);
  std::vector<std::unique_ptr<Tap>> taps;
  size_t next_snapshot = 0;  // image listener only
  // Snapshot events: the task-state listener arms, the image listener takes the next frame. In lockstep the
  // task state of tick n is published before the sim renders tick n + 1, so that frame shows the event.
  std::atomic<bool> snapshot_armed{false};
  std::mutex task_mutex;
  bool have_task = false;
  msg::TaskState last_task;
  auto watch_task = [&](const RawSample& s) {
    msg::TaskState t;
    if (!dds::DeserializeBytes<msg::TaskStatePubSubType>(s.cdr.data(), s.cdr.size(), t)) return;
    std::lock_guard<std::mutex> lock(task_mutex);
    bool event = false;
    if (options.snapshot_touchdown && t.phase() == msg::PHASE_CONTACT_DWELL &&
        (!have_task || last_task.phase() != msg::PHASE_CONTACT_DWELL)) {
      event = true;
    }
    for (size_t k = 0; options.snapshot_done && k < t.spots().size(); ++k) {
      if (t.spots()[k] == msg::SPOT_DONE && (!have_task || last_task.spots()[k] != msg::SPOT_DONE)) event = true;
    }
    if (event) snapshot_armed = true;
    last_task = t;
    have_task = true;
  };
  const bool events = options.snapshot_touchdown || options.snapshot_done;
  for (size_t i = 0; i < specs.size(); ++i) {
    const bool image = specs[i]->topic == dds::topics::kImage;
    TickFilter filter;
    if (image && !options.images) {
      filter = [&options, &next_snapshot, &snapshot_armed](uint64_t tick) {
        const bool armed = snapshot_armed.exchange(false);
        if (next_snapshot >= options.snapshot_ticks.size() || tick < options.snapshot_ticks[next_snapshot]) return armed;
        while (next_snapshot < options.snapshot_ticks.size() && options.snapshot_ticks[next_snapshot] <= tick) {
          ++next_snapshot;
        }
        return true;
      };
    }
    channels[i].filtered = static_cast<bool>(filter);
    SampleHandler handler = push;
    if (events && !options.images && specs[i]->topic == dds::topics::kTaskState) {
      handler = [&push, &watch_task](RawSample&& s) {
        watch_task(s);
        push(std::move(s));
      };
    }
    taps.push_back(MakeTap(participant, *specs[i], i, image ? kImageDepth : kDepth, handler, filter));
  }
  service::HeartbeatPublisher heartbeat(participant, "record");

  std::fprintf(stderr, "hfv-record: recording %zu topics (%s clock, domain %d) into %s\n", specs.size(),
               startup.clock_mode.c_str(), startup.domain_id, options.out_path.c_str());
  const auto start = std::chrono::steady_clock::now();
  auto last_heartbeat = start - std::chrono::seconds(2);
  uint64_t written = 0;
  std::unique_ptr<msg::CameraImage> image_scratch;  // this thread only
  auto drain = [&] {
    {
      std::lock_guard<std::mutex> lock(queue_mutex);
      batch.swap(queue);
    }
    for (RawSample& s : batch) {
      ChannelState& c = channels[s.tap_id];
      auto [it, fresh] = c.last_seq.emplace(s.writer, s.seq);
      if (!fresh && !c.filtered) {
        if (s.seq > it->second + 1) c.seq_gaps += s.seq - it->second - 1;
        it->second = s.seq;
      }
      const uint64_t publish_time = static_cast<uint64_t>(std::max<int64_t>(0, s.stamp_ns));
      if (c.write_cdr) {
        writer.WriteMessage(c.channel_id, static_cast<uint32_t>(s.seq), static_cast<uint64_t>(s.received_steady_ns),
                            publish_time, s.cdr.data(), s.cdr.size());
        c.written++;
        ++written;
      }
      if (c.foxglove_channel >= 0) {
        if (!image_scratch) image_scratch = std::make_unique<msg::CameraImage>();
        if (dds::DeserializeBytes<msg::CameraImagePubSubType>(s.cdr.data(), s.cdr.size(), *image_scratch)) {
          const std::string json = foxglove::RawImageJson(*image_scratch);
          if (!json.empty()) {
            writer.WriteMessage(static_cast<uint16_t>(c.foxglove_channel), static_cast<uint32_t>(s.seq),
                                static_cast<uint64_t>(s.received_steady_ns), publish_time,
                                reinterpret_cast<const uint8_t*>(json.data()), json.size());
            c.foxglove_written++;
            ++written;
          }
        }
      }
    }
    batch.clear();
  };
  // Lockstep: the sim waits for the services it is told to await (deploy/up adds "record") before tick 0, so
  // report STARTING until the streams of the six services have matched writers here; nothing of tick 0 is lost.
  if (startup.clock_mode == "lockstep") {
    const std::vector<std::string> needed = {dds::topics::kClock,        dds::topics::kGroundTruth,
                                             dds::topics::kMeasuredJs,   dds::topics::kFeatures,
                                             dds::topics::kMeasuredCf,   dds::topics::kServoJp,
                                             dds::topics::kControlStatus, dds::topics::kTaskState};
    auto missing = [&] {
      std::string m;
      for (size_t i = 0; i < specs.size(); ++i) {
        if (std::find(needed.begin(), needed.end(), specs[i]->topic) == needed.end()) continue;
        if (taps[i]->MatchedWriters() < 1) m += (m.empty() ? "" : ", ") + specs[i]->topic;
      }
      return m;
    };
    const auto wait_start = std::chrono::steady_clock::now();
    std::string m = missing();
    while (!m.empty() && !service::StopRequested() &&
           std::chrono::steady_clock::now() - wait_start < std::chrono::seconds(120)) {
      heartbeat.Publish(0, SteadyNowNs(), msg::SERVICE_STARTING, msg::HOLD_STARTUP, 0, 0, 0, 0);
      service::SleepUnlessStopped(std::chrono::milliseconds(100));
      drain();
      m = missing();
    }
    if (!m.empty()) std::fprintf(stderr, "hfv-record: starting without writers on: %s\n", m.c_str());
  }
  while (!service::StopRequested()) {
    service::SleepUnlessStopped(std::chrono::milliseconds(5));
    drain();
    if (writer.OpenChunkAge() >= std::chrono::milliseconds(options.chunk_ms)) writer.FlushChunk();
    const auto now = std::chrono::steady_clock::now();
    if (now - last_heartbeat >= std::chrono::seconds(1)) {
      heartbeat.Publish(0, SteadyNowNs(), msg::SERVICE_ACTIVE, 0, written, 0, 0, 0);
      last_heartbeat = now;
    }
    if (options.duration_s >= 0 && now - start >= std::chrono::duration<double>(options.duration_s)) break;
  }
  taps.clear();  // no more samples
  drain();

  mcap::Metadata end{"hfv.recording.end", {}};
  end.entries["stop_wall_ns"] = std::to_string(WallNowNs());
  for (const auto& c : channels) {
    end.entries[c.spec->topic + ".messages"] = std::to_string(c.written);
    if (c.foxglove_channel >= 0) end.entries[std::string(foxglove::kImageTopic) + ".messages"] = std::to_string(c.foxglove_written);
    if (!c.filtered) end.entries[c.spec->topic + ".seq_gaps"] = std::to_string(c.seq_gaps);
  }
  writer.AddMetadata(end);
  writer.Close();

  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("hfv-record: wrote %s: %" PRIu64 " messages in %u chunks, %" PRIu64 " bytes, %.2f s\n",
              options.out_path.c_str(), writer.statistics().message_count, writer.statistics().chunk_count,
              writer.BytesWritten(), secs);
  std::printf("hfv-record: chunk records %" PRIu64 " bytes, stored %" PRIu64 " bytes (%s, ratio %.2f)\n",
              writer.ChunkBytesUncompressed(), writer.ChunkBytesStored(),
              options.compression.empty() ? "none" : options.compression.c_str(),
              writer.ChunkBytesStored() > 0
                  ? static_cast<double>(writer.ChunkBytesUncompressed()) / static_cast<double>(writer.ChunkBytesStored())
                  : 1.0);
  std::printf("%-24s %-28s %10s %9s\n", "topic", "type", "messages", "seq_gaps");
  for (const auto& c : channels) {
    if (c.write_cdr) {
      std::printf("%-24s %-28s %10" PRIu64 " %9s\n", c.spec->topic.c_str(), c.spec->type_name.c_str(), c.written,
                  c.filtered ? "-" : std::to_string(c.seq_gaps).c_str());
    }
    if (c.foxglove_channel >= 0) {
      std::printf("%-24s %-28s %10" PRIu64 " %9s\n", foxglove::kImageTopic, foxglove::kRawImageSchemaName,
                  c.foxglove_written, "-");
    }
  }
  std::fflush(stdout);
  return 0;
}

}  // namespace hfv::record
