// Closed-loop probe for deploy/bench (docs/PERFORMANCE.md; numbers only): beside a running system, counts what
// arrives on the small streams of the loop and the deadline misses every service reports in its heartbeat, until
// SIGINT/SIGTERM, then prints one JSON object on stdout. The camera image is not subscribed (a 921 600-byte stream
// would load the loop it measures): hfv-sim logs its own image and physics rates.
//   rates (first to last reception): PSM1/measured_js (one per physics step in realtime), wrench samples (the
//   sum of PSM1/raw_cf counts), PSM1/body/measured_cf, hfv/features, PSM1/servo_jp;
//   deadline misses: the probe's own readers (realtime QoS) and each service's heartbeat total (last value).
//   --stages (lockstep): the DDS source timestamps (each writer's clock at write) of every tick's joint state
//   (sim), features (camera), target pose (controller), joint command (ik), filtered wrench (force) and directive
//   (supervisor), matched by tick: the median time of each stage of the loop (realtime: also its 95th and 99th
//   percentiles). The probe's own readers add to the load, so deploy/bench runs it as a separate pass. In
//   realtime a tick is one camera frame, and one more stage comes first: from the frame's stamp (hfv-sim's
//   CLOCK_MONOTONIC when it took the frame's snapshot, carried by the features) to the camera's write of its
//   features (render, the image's transport, extraction).
// Usage: loop_probe --domain N --clock lockstep|realtime [--stages]
#include <hfv/msg/hfvPubSubTypes.h>

#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"
#include "sorted_quantile.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Reception times of one stream, updated from its reader's validator (which runs on every received sample).
struct Arrivals {
  std::atomic<uint64_t> n{0}, units{0};
  std::atomic<int64_t> first_ns{0}, last_ns{0};
  void Note(uint64_t count_units) {
    const int64_t now = NowNs();
    int64_t zero = 0;
    first_ns.compare_exchange_strong(zero, now);
    last_ns = now;
    n++;
    units += count_units;
  }
  double Hz(bool by_units) const {
    const double span = (last_ns.load() - first_ns.load()) * 1e-9;
    const uint64_t k = by_units ? units.load() : n.load();
    return span > 0.0 && k > 1 ? static_cast<double>(k - 1) / span : 0.0;
  }
};

// Source timestamps by tick of one stream (--stages), and the header stamps.
template <class PST>
class StageStamps {
 public:
  StageStamps(hfv::dds::Participant& p, const std::string& topic, const std::string& profile)
      : reader_(p, topic, profile, 1 << 16) {}
  void Drain() {
    typename PST::type m;
    hfv::dds::ReceiveInfo info;
    while (reader_.Pop(m, &info)) {
      stamps_[m.header().tick()] = info.source_timestamp_ns;
      header_stamps_[m.header().tick()] = m.header().stamp_ns();
    }
  }
  const std::map<uint64_t, int64_t>& stamps() const { return stamps_; }
  const std::map<uint64_t, int64_t>& header_stamps() const { return header_stamps_; }

 private:
  hfv::dds::Reader<PST> reader_;
  std::map<uint64_t, int64_t> stamps_;
  std::map<uint64_t, int64_t> header_stamps_;
};

// CLOCK_REALTIME (Fast DDS source timestamps) minus CLOCK_MONOTONIC (realtime header stamps), in ns.
int64_t RealtimeMinusMonotonicNs() {
  timespec r{}, m{};
  clock_gettime(CLOCK_REALTIME, &r);
  clock_gettime(CLOCK_MONOTONIC, &m);
  return (int64_t{r.tv_sec} - m.tv_sec) * 1000000000 + (r.tv_nsec - m.tv_nsec);
}

// The median, 95th and 99th percentiles of a stage over ticks [us], and the number of ticks.
struct StageTimes {
  double p50 = 0.0, p95 = 0.0, p99 = 0.0;
  size_t n = 0;
};

// Over ticks n: to(n + shift) - from(n).
StageTimes Stage(const std::map<uint64_t, int64_t>& from, const std::map<uint64_t, int64_t>& to, uint64_t shift = 0) {
  std::vector<int64_t> d;
  for (const auto& [tick, t0] : from) {
    auto it = to.find(tick + shift);
    if (it != to.end()) d.push_back(it->second - t0);
  }
  std::sort(d.begin(), d.end());
  return {SortedQuantileUs(d, 0.5), SortedQuantileUs(d, 0.95), SortedQuantileUs(d, 0.99), d.size()};
}

int RunStages(hfv::dds::Participant& p) {
  const std::string sensor = p.Profile(QosClass::kSensor), command = p.Profile(QosClass::kCommand);
  StageStamps<msg::JointStatePubSubType> js(p, topics::kMeasuredJs, sensor);
  StageStamps<msg::FeaturesPubSubType> features(p, topics::kFeatures, sensor);
  StageStamps<msg::CartesianPosePubSubType> target(p, topics::kServoCp, command);
  StageStamps<msg::JointCommandPubSubType> cmd(p, topics::kServoJp, command);
  StageStamps<msg::FilteredWrenchPubSubType> cf(p, topics::kMeasuredCf, sensor);
  StageStamps<msg::DirectivePubSubType> directive(p, topics::kDirective, command);
  auto drain = [&] {
    js.Drain();
    features.Drain();
    target.Drain();
    cmd.Drain();
    cf.Drain();
    directive.Drain();
  };
  while (!hfv::service::StopRequested()) {
    hfv::service::SleepUnlessStopped(std::chrono::milliseconds(50));
    drain();
  }
  drain();
  if (p.options().clock_mode == "realtime") {
    // One tick = one frame: frame stamp -> features -> target -> command (features carry the frame's stamp).
    std::map<uint64_t, int64_t> frame;
    const int64_t offset = RealtimeMinusMonotonicNs();
    for (const auto& [tick, stamp] : features.header_stamps()) frame[tick] = stamp + offset;
    const auto camera = Stage(frame, features.stamps());
    const auto controller = Stage(features.stamps(), target.stamps());
    const auto ik = Stage(target.stamps(), cmd.stamps());
    const auto total = Stage(frame, cmd.stamps());
    std::printf("{\"clock\": \"realtime\", \"frames\": %zu", total.n);
    for (const auto& [key, pick] : {std::pair<const char*, double StageTimes::*>{"stage_median_us", &StageTimes::p50},
                                    {"stage_p95_us", &StageTimes::p95},
                                    {"stage_p99_us", &StageTimes::p99}}) {
      std::printf(", \"%s\": {\"frame_stamp_to_camera_features\": %.1f, \"camera_features_to_controller_target\": %.1f, "
                  "\"controller_target_to_ik_command\": %.1f, \"frame_stamp_to_ik_command\": %.1f}",
                  key, camera.*pick, controller.*pick, ik.*pick, total.*pick);
    }
    std::printf("}\n");
    return 0;
  }
  const auto tick = Stage(js.stamps(), js.stamps(), 1);
  const auto camera = Stage(js.stamps(), features.stamps());
  const auto controller = Stage(features.stamps(), target.stamps());
  const auto ik = Stage(target.stamps(), cmd.stamps());
  const auto sim = Stage(cmd.stamps(), js.stamps(), 1);
  const auto force = Stage(js.stamps(), cf.stamps());
  const auto supervisor = Stage(js.stamps(), directive.stamps());
  std::printf("{\"clock\": \"lockstep\", \"ticks\": %zu, \"stage_median_us\": {\"tick\": %.1f, "
              "\"sim_js_to_camera_features\": %.1f, \"camera_features_to_controller_target\": %.1f, "
              "\"controller_target_to_ik_command\": %.1f, \"ik_command_to_sim_next_js\": %.1f, "
              "\"sim_js_to_force_wrench\": %.1f, \"sim_js_to_supervisor_directive\": %.1f}}\n",
              tick.n, tick.p50, camera.p50, controller.p50, ik.p50, sim.p50, force.p50, supervisor.p50);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int domain = 0;
  std::string clock = "realtime";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--domain") domain = std::atoi(argv[i + 1]);
    if (a == "--clock") clock = argv[i + 1];
  }
  bool stages = false;
  std::string security;  // --security DIR|off (dds::ResolveSecurityDir); the identity is hfv-test (read-only)
  for (int i = 1; i < argc; ++i) {
    stages = stages || std::string(argv[i]) == "--stages";
    if (std::string(argv[i]) == "--security" && i + 1 < argc) security = argv[i + 1];
  }
  hfv::service::InstallStopHandlers();
  hfv::dds::ParticipantOptions po;
  po.domain_id = domain;
  po.clock_mode = clock;
  po.name = "loop_probe";
  po.security_dir = hfv::dds::ResolveSecurityDir(security);
  po.identity = "hfv-test";
  hfv::dds::Participant p(po);
  if (stages) return RunStages(p);
  Arrivals js, raw, cf, features, commands;
  std::mutex hb_mutex;
  std::map<std::string, uint64_t> hb_misses;
  const std::string sensor = p.Profile(QosClass::kSensor), command = p.Profile(QosClass::kCommand);
  hfv::dds::Reader<msg::JointStatePubSubType> js_r(p, topics::kMeasuredJs, sensor, 0, [&](const msg::JointState&) {
    js.Note(1);
    return true;
  });
  hfv::dds::Reader<msg::RawWrenchPubSubType> raw_r(p, topics::kRawWrench, sensor, 0, [&](const msg::RawWrench& m) {
    raw.Note(m.count());
    return true;
  });
  hfv::dds::Reader<msg::FilteredWrenchPubSubType> cf_r(p, topics::kMeasuredCf, sensor, 0,
                                                       [&](const msg::FilteredWrench&) {
                                                         cf.Note(1);
                                                         return true;
                                                       });
  hfv::dds::Reader<msg::FeaturesPubSubType> f_r(p, topics::kFeatures, sensor, 0, [&](const msg::Features&) {
    features.Note(1);
    return true;
  });
  hfv::dds::Reader<msg::JointCommandPubSubType> c_r(p, topics::kServoJp, command, 0, [&](const msg::JointCommand&) {
    commands.Note(1);
    return true;
  });
  hfv::dds::Reader<msg::HeartbeatPubSubType> hb_r(
      p, topics::kHeartbeat, 0, [&](const msg::Heartbeat& h) {
        const std::string name = hfv::service::ServiceName(h);
        std::lock_guard<std::mutex> lock(hb_mutex);
        hb_misses[name] = std::max(hb_misses[name], static_cast<uint64_t>(h.deadline_misses()));
        return true;
      });
  while (!hfv::service::StopRequested()) hfv::service::SleepUnlessStopped(std::chrono::milliseconds(100));

  std::printf("{\"clock\": \"%s\", \"rates_hz\": {\"joint_state\": %.3f, \"wrench_samples\": %.3f, "
              "\"raw_wrench_msgs\": %.3f, \"filtered_wrench\": %.3f, \"features\": %.3f, \"commands\": %.3f},\n",
              clock.c_str(), js.Hz(false), raw.Hz(true), raw.Hz(false), cf.Hz(false), features.Hz(false),
              commands.Hz(false));
  std::printf(" \"received\": {\"joint_state\": %llu, \"wrench_samples\": %llu, \"features\": %llu, \"commands\": %llu},\n",
              static_cast<unsigned long long>(js.n.load()), static_cast<unsigned long long>(raw.units.load()),
              static_cast<unsigned long long>(features.n.load()), static_cast<unsigned long long>(commands.n.load()));
  std::printf(" \"probe_deadline_misses\": {\"joint_state\": %llu, \"raw_wrench\": %llu, \"filtered_wrench\": %llu, "
              "\"features\": %llu, \"commands\": %llu},\n",
              static_cast<unsigned long long>(js_r.counters().deadline_misses.load()),
              static_cast<unsigned long long>(raw_r.counters().deadline_misses.load()),
              static_cast<unsigned long long>(cf_r.counters().deadline_misses.load()),
              static_cast<unsigned long long>(f_r.counters().deadline_misses.load()),
              static_cast<unsigned long long>(c_r.counters().deadline_misses.load()));
  std::printf(" \"service_deadline_misses\": {");
  std::lock_guard<std::mutex> lock(hb_mutex);
  bool first = true;
  for (const auto& [name, n] : hb_misses) {
    std::printf("%s\"%s\": %llu", first ? "" : ", ", name.c_str(), static_cast<unsigned long long>(n));
    first = false;
  }
  std::printf("}}\n");
  return 0;
}
