#include "replay/replayer.hpp"

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>

#include "dds/participant.hpp"
#include "mcap/mcap.hpp"
#include "service/service.hpp"
#include "wire/wire.hpp"

namespace hfv::replay {

namespace {

struct Output {
  std::unique_ptr<wire::RawWriter> writer;
  uint64_t published = 0, failed = 0;
};

std::string RecordedClockMode(const mcap::ReadSummary& s) {
  for (const auto& m : s.metadata) {
    if (m.name != "hfv.recording") continue;
    auto it = m.entries.find("clock_mode");
    if (it != m.entries.end()) return it->second;
  }
  return "";
}

const char* kUsage =
    "hfv-replay: publishes an hfv-record MCAP file back onto DDS\n"
    "usage: hfv-replay --in FILE.mcap [--domain N] [--clock lockstep|realtime] [--profiles FILE]\n"
    "                  [--rig ID] [--rate X | --as-fast-as-possible] [--topics a,b,...] [--wait-match S]\n"
    "                  [--security DIR|off]\n"
    "  --domain N             DDS domain (default 0)\n"
    "  --clock MODE           QoS profile set (default: the recording's clock mode)\n"
    "  --rig ID               publish into this rig's DDS partition (default: none)\n"
    "  --security DIR         DDS Security folder of deploy/pki (default $HFV_SECURITY, else runs/live/pki),\n"
    "                         or off; with it, only a rig whose id starts with 'replay' can be replayed into\n"
    "  --rate X               X times the recorded pace (publish-time deltas; default 1)\n"
    "  --as-fast-as-possible  no pacing\n"
    "  --topics a,b           only these topics\n"
    "  --wait-match S         wait up to S s for readers before publishing (default 2)\n"
    "Exit codes: 0 done, 1 bad file or failed writes, 2 bad command line.\n";

double Number(const std::string& flag, const std::string& v, double min) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0' || !(x >= min)) {
    throw std::invalid_argument(flag + " '" + v + "': expected a number >= " + std::to_string(min));
  }
  return x;
}

}  // namespace

int RunReplay(const ReplayOptions& options) {
  mcap::ReadOptions ro;
  ro.allow_truncated = true;
  // Pass 1: channels, metadata and whether the file is complete (no message is kept).
  const mcap::ReadSummary summary = mcap::ReadFile(options.in_path, ro, nullptr);
  if (!summary.complete) std::fprintf(stderr, "hfv-replay: warning: %s\n", summary.truncation.c_str());

  std::string clock_mode = options.clock_mode;
  if (clock_mode.empty()) clock_mode = RecordedClockMode(summary);
  if (clock_mode.empty()) clock_mode = "lockstep";

  dds::ParticipantOptions po;
  po.domain_id = options.domain_id;
  po.profiles_file = options.profiles_file;
  po.rig = options.rig;
  po.clock_mode = clock_mode;
  po.name = "hfv-replay";
  po.security_dir = dds::ResolveSecurityDir(options.security);
  po.identity = "hfv-replay";
  if (!po.security_dir.empty() && options.rig.rfind("replay", 0) != 0) {
    throw dds::DdsError("with DDS Security, hfv-replay may publish only into a rig whose id starts with 'replay' "
                        "(--rig replay...), never into a live one; or give --security off");
  }
  dds::Participant participant(po);

  std::map<uint16_t, Output> outputs;
  for (const auto& [id, channel] : summary.channels) {
    if (!options.topics.empty() &&
        std::find(options.topics.begin(), options.topics.end(), channel.topic) == options.topics.end()) {
      continue;
    }
    const auto schema = summary.schemas.find(channel.schema_id);
    const wire::TopicSpec* spec = wire::FindTopic(channel.topic);
    if (schema == summary.schemas.end() || spec == nullptr || schema->second.name != spec->type_name ||
        channel.message_encoding != "cdr") {
      std::fprintf(stderr, "hfv-replay: skipping channel '%s' (not an hfv topic with its wire type)\n",
                   channel.topic.c_str());
      continue;
    }
    if (summary.messages_per_channel.count(id) == 0) continue;  // nothing to publish
    // Images keep their profile's history: a writer's pool is depth x 0.9 MB in shared memory.
    outputs[id].writer = wire::MakeRawWriter(participant, *spec, spec->topic == dds::topics::kImage ? 1 : 1024);
  }
  for (const auto& t : options.topics) {
    bool found = false;
    for (const auto& [id, o] : outputs) found = found || o.writer->spec().topic == t;
    if (!found) std::fprintf(stderr, "hfv-replay: warning: --topics '%s' has no messages in the recording\n", t.c_str());
  }

  const auto match_deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(options.wait_match_s);
  while (std::chrono::steady_clock::now() < match_deadline && !service::StopRequested()) {
    bool all = true;
    for (const auto& [id, o] : outputs) all = all && o.writer->MatchedReaders() > 0;
    if (all) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  std::fprintf(stderr, "hfv-replay: publishing %zu topics from %s (%s clock, domain %d, %s)\n", outputs.size(),
               options.in_path.c_str(), clock_mode.c_str(), options.domain_id,
               options.as_fast_as_possible ? "as fast as possible"
                                           : ("rate " + std::to_string(options.rate)).c_str());
  using Clock = std::chrono::steady_clock;
  bool started = false;
  uint64_t base_publish = 0, previous_publish = 0, rebased = 0;
  Clock::time_point base_wall;
  const auto t_start = Clock::now();
  struct Stop {};
  try {
    mcap::ReadFile(options.in_path, ro, [&](const mcap::Message& m, const mcap::Channel&) {
      if (service::StopRequested()) throw Stop{};
      auto it = outputs.find(m.channel_id);
      if (it == outputs.end()) return;
      if (!options.as_fast_as_possible) {
        if (!started) {
          started = true;
          base_publish = m.publish_time;
          base_wall = Clock::now();
        } else if (m.publish_time > previous_publish + 10'000'000'000ull ||
                   m.publish_time + 10'000'000'000ull < previous_publish) {
          ++rebased;  // a jump of more than 10 s: continue from here instead of waiting for it
          base_publish = m.publish_time;
          base_wall = Clock::now();
        }
        previous_publish = m.publish_time;
        if (m.publish_time > base_publish) {
          const auto due = base_wall + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                                           static_cast<double>(m.publish_time - base_publish) * 1e-9 / options.rate));
          std::this_thread::sleep_until(due);
        }
      }
      if (it->second.writer->Write(m.data.data(), m.data.size())) {
        it->second.published++;
      } else {
        it->second.failed++;
      }
    });
  } catch (const Stop&) {
    std::fprintf(stderr, "hfv-replay: stopped\n");
  }
  // Let reliable writers deliver what they hold before the participant goes away.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double secs = std::chrono::duration<double>(Clock::now() - t_start).count();
  uint64_t total = 0, failed = 0;
  for (const auto& [id, o] : outputs) {
    total += o.published;
    failed += o.failed;
  }
  std::printf("hfv-replay: published %" PRIu64 " messages (%" PRIu64 " failed) in %.2f s%s\n", total, failed, secs,
              rebased ? (", " + std::to_string(rebased) + " re-based jumps").c_str() : "");
  std::printf("%-24s %10s %7s\n", "topic", "published", "failed");
  for (const auto& [id, o] : outputs) {
    std::printf("%-24s %10" PRIu64 " %7" PRIu64 "\n", o.writer->spec().topic.c_str(), o.published, o.failed);
  }
  std::fflush(stdout);
  return failed == 0 ? 0 : 1;
}

int Main(int argc, char** argv) {
  hfv::replay::ReplayOptions o;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      }
      if (a == "--as-fast-as-possible") {
        o.as_fast_as_possible = true;
        continue;
      }
      if (i + 1 >= argc) throw std::invalid_argument(a + ": missing value (or unknown flag)");
      const std::string v = argv[++i];
      if (a == "--in") {
        o.in_path = v;
      } else if (a == "--domain") {
        o.domain_id = static_cast<int>(Number(a, v, 0));
      } else if (a == "--clock") {
        if (v != "lockstep" && v != "realtime") throw std::invalid_argument("--clock '" + v + "': lockstep or realtime");
        o.clock_mode = v;
      } else if (a == "--profiles") {
        o.profiles_file = v;
      } else if (a == "--security") {
        if (v.empty()) throw std::invalid_argument("--security '': a folder made by deploy/pki, or off");
        o.security = v;
      } else if (a == "--rig") {
        if (v.empty() || !hfv::dds::IsValidRigId(v)) throw std::invalid_argument("--rig '" + v + "': letters, digits, '_'");
        o.rig = v;
      } else if (a == "--rate") {
        o.rate = Number(a, v, 1e-6);
      } else if (a == "--topics") {
        std::stringstream ss(v);
        std::string t;
        while (std::getline(ss, t, ',')) {
          if (!t.empty()) o.topics.push_back(t);
        }
      } else if (a == "--wait-match") {
        o.wait_match_s = Number(a, v, 0);
      } else {
        throw std::invalid_argument("unknown flag '" + a + "'");
      }
    }
    if (o.in_path.empty()) throw std::invalid_argument("--in FILE.mcap is required");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-replay: %s\n%s", e.what(), kUsage);
    return 2;
  }
  hfv::service::InstallStopHandlers();
  try {
    return hfv::replay::RunReplay(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-replay: %s\n", e.what());
    return 1;
  }
}

}  // namespace hfv::replay
