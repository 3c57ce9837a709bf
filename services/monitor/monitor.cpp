#include "monitor/monitor.hpp"

#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/rtps/participant/ParticipantDiscoveryInfo.h>
#include <fastdds/rtps/reader/ReaderDiscoveryInfo.h>
#include <fastdds/rtps/writer/WriterDiscoveryInfo.h>
#include <fastrtps/utils/IPLocator.h>
#include <unistd.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/endpoint.hpp"
#include "dds/topics.hpp"
#include "enums/wire_enums.hpp"
#include "mcap/omgidl.hpp"
#include "service/service.hpp"
#include "wire/wire.hpp"

namespace hfv::monitor {

namespace {

namespace msg = hfv::msg;
namespace fdds = eprosima::fastdds::dds;
namespace rtps = eprosima::fastrtps::rtps;
using wire::RawSample;
using wire::TopicSpec;
using Clock = std::chrono::steady_clock;
using Prefix = std::array<uint8_t, 12>;

class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

const char* kUsage =
    "usage: hfv-monitor [--domain N] [--clock lockstep|realtime] [--profiles FILE] [--rig ID]\n"
    "                   [--host-address IP (--peers IP,... | --discovery-server IP:PORT)]\n"
    "                   [--security DIR|off] [--identity NAME] COMMAND ...\n"
    "  list   [--duration S]                                 topics, types, writers, readers, processes\n"
    "  echo   TOPIC [--once] [--csv] [--count N] [--duration S]  decoded samples\n"
    "  hz     TOPIC [--count N] [--duration S]               rate, min/max period, jitter\n"
    "  delay  TOPIC [--count N] [--duration S]               source stamp -> reception latency\n"
    "  status [--count FRAMES] [--duration S] [--period-ms MS] [--plain]  live dashboard\n"
    "  info   TOPIC [--duration S]                           type, QoS, writers and readers: processes, hosts\n"
    "  bw     TOPIC [--count N] [--duration S]               bandwidth: bytes/s, mean and max sample size\n"
    "  pub    tare|pause|resume|skip|abort|clear-commander [--yes] [--timeout S]\n"
    "                                                        an operator request (hfv/force_tare, hfv/operator;\n"
    "                                                        clear-commander: hfv-sim's hold for a refused writer);\n"
    "                                                        all but tare move the arm: they ask\n"
    "                                                        for confirmation unless --yes is given\n"
    "DDS Security: --security is the deploy/pki folder (default $HFV_SECURITY, else runs/live/pki; `off`:\n"
    "none); the identity is hfv-monitor (read-only), or hfv-operator for pub, unless --identity says.\n"
    "The domain defaults to $HFV_DOMAIN_ID (else 0); the clock mode, when --clock is not given, is the running\n"
    "system's (hfv/clock's mode; realtime when no clock is found within 2 s).\n";

struct Args {
  int domain = 0;
  std::string clock = "realtime";
  bool clock_given = false;  ///< --clock given; else found from the running system
  bool yes = false;          ///< pub: no confirmation prompt
  double timeout_s = 5.0;    ///< pub: wait this long for the reader and its acknowledgement
  std::string profiles;
  std::string rig;  ///< watch this rig's partition ("": the default partition)
  std::string host_address, discovery_server;  ///< multi-host placement (see hfv::dds::ParticipantOptions)
  std::vector<std::string> peers;
  std::string security;  ///< --security (dds::ResolveSecurityDir)
  std::string identity;  ///< --identity ("": hfv-monitor, or hfv-operator for pub)
  std::string command;
  std::string topic;
  bool once = false, csv = false, plain = false;
  long count = -1;
  double duration_s = -1.0;
  int period_ms = 500;
};

double Number(const std::string& flag, const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0' || !(x >= 0)) throw UsageError(flag + " '" + v + "': expected a number >= 0");
  return x;
}

const std::set<std::string> kPubActions = {"tare", "pause", "resume", "skip", "abort", "clear-commander"};
const std::map<std::string, const char*> kQuestions = {
    {"pause", "Pause the task"},
    {"resume", "Resume the task"},
    {"skip", "Skip the current spot (it is marked failed)"},
    {"abort", "Abort the run (FAULT: the arm holds where it is)"},
    {"clear-commander", "End hfv-sim's hold for a refused commander (the next joint command's writer is latched)"}};

Args Parse(const std::vector<std::string>& a) {
  Args r;
  if (const char* env = std::getenv("HFV_DOMAIN_ID"); env != nullptr && *env != '\0') {
    r.domain = static_cast<int>(Number("HFV_DOMAIN_ID", env));
  }
  for (size_t i = 0; i < a.size(); ++i) {
    const std::string& k = a[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= a.size()) throw UsageError(k + ": missing value");
      return a[++i];
    };
    if (k == "--help" || k == "-h") {
      r.command = "help";
      return r;
    } else if (k == "--domain") {
      r.domain = static_cast<int>(Number(k, value()));
    } else if (k == "--clock") {
      r.clock = value();
      if (r.clock != "lockstep" && r.clock != "realtime") throw UsageError("--clock: lockstep or realtime");
      r.clock_given = true;
    } else if (k == "--yes" || k == "-y") {
      r.yes = true;
    } else if (k == "--timeout") {
      r.timeout_s = Number(k, value());
    } else if (k == "--profiles") {
      r.profiles = value();
    } else if (k == "--rig") {
      r.rig = value();
      if (r.rig.empty() || !dds::IsValidRigId(r.rig)) throw UsageError("--rig: letters, digits and '_' only");
    } else if (k == "--host-address") {
      r.host_address = value();
      if (!dds::IsIpv4Address(r.host_address)) throw UsageError("--host-address: an IPv4 address");
    } else if (k == "--peers") {
      std::stringstream list(value());
      for (std::string p; std::getline(list, p, ',');) {
        if (!dds::IsIpv4Address(p)) throw UsageError("--peers: '" + p + "' is not an IPv4 address");
        r.peers.push_back(p);
      }
    } else if (k == "--discovery-server") {
      r.discovery_server = value();
    } else if (k == "--security") {
      r.security = value();
      if (r.security.empty()) throw UsageError("--security: a folder made by deploy/pki, or off");
    } else if (k == "--identity") {
      r.identity = value();
      if (r.identity.empty()) throw UsageError("--identity: a name such as hfv-monitor");
    } else if (k == "--once") {
      r.once = true;
    } else if (k == "--csv") {
      r.csv = true;
    } else if (k == "--plain") {
      r.plain = true;
    } else if (k == "--count") {
      r.count = static_cast<long>(Number(k, value()));
    } else if (k == "--duration") {
      r.duration_s = Number(k, value());
    } else if (k == "--period-ms") {
      r.period_ms = std::max(10, static_cast<int>(Number(k, value())));
    } else if (!k.empty() && k[0] == '-') {
      throw UsageError("unknown flag '" + k + "'");
    } else if (r.command.empty()) {
      r.command = k;
    } else if (r.topic.empty()) {
      r.topic = k;
    } else {
      throw UsageError("unexpected argument '" + k + "'");
    }
  }
  if (r.command.empty()) throw UsageError("no command");
  static const std::set<std::string> kCommands = {"list", "echo", "hz", "delay", "status", "info", "bw", "pub"};
  if (kCommands.count(r.command) == 0) throw UsageError("unknown command '" + r.command + "'");
  if ((r.command == "echo" || r.command == "hz" || r.command == "delay" || r.command == "info" ||
       r.command == "bw") && r.topic.empty()) {
    throw UsageError(r.command + " needs a TOPIC");
  }
  if (r.command == "pub") {
    if (kPubActions.count(r.topic) == 0) throw UsageError("pub: one of tare, pause, resume, skip, abort");
  } else if (!r.topic.empty() && wire::FindTopic(r.topic) == nullptr) {
    throw UsageError("'" + r.topic + "' is not an hfv topic (see common/dds/topics.hpp or `hfv-monitor list`)");
  }
  if (r.once) r.count = 1;
  return r;
}

const mcap::IdlModel& Idl() {
  static const mcap::IdlModel model(wire::WireIdl());
  return model;
}

std::map<std::string, mcap::CdrField> Fields(const TopicSpec& spec, const RawSample& s) {
  std::map<std::string, mcap::CdrField> out;
  for (auto& f : mcap::DecodeCdr(Idl(), spec.type_name, s.cdr.data(), s.cdr.size())) out[f.path] = std::move(f);
  return out;
}

/// Samples of some taps, collected on listener threads, popped by the command's loop.
class Inbox {
 public:
  wire::SampleHandler Handler() {
    return [this](RawSample&& s) {
      std::lock_guard<std::mutex> lock(mutex_);
      samples_.push_back(std::move(s));
    };
  }
  std::vector<RawSample> Take() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<RawSample> out(std::make_move_iterator(samples_.begin()), std::make_move_iterator(samples_.end()));
    samples_.clear();
    return out;
  }

 private:
  std::mutex mutex_;
  std::deque<RawSample> samples_;
};

/// Runs `step` every `period` until a stop, the duration, or `step` returning false.
void Loop(const Args& args, std::chrono::milliseconds period, const std::function<bool()>& step) {
  const auto start = Clock::now();
  while (!service::StopRequested()) {
    if (!step()) return;
    if (args.duration_s >= 0 && Clock::now() - start >= std::chrono::duration<double>(args.duration_s)) return;
    service::SleepUnlessStopped(period);
  }
}

dds::ParticipantOptions Options(const Args& a, fdds::DomainParticipantListener* listener = nullptr) {
  dds::ParticipantOptions o;
  o.domain_id = a.domain;
  o.clock_mode = a.clock;
  o.profiles_file = a.profiles;
  o.rig = a.rig;
  o.host_address = a.host_address;
  o.peers = a.peers;
  o.discovery_server = a.discovery_server;
  o.name = "hfv-monitor";
  o.security_dir = dds::ResolveSecurityDir(a.security);
  // The operator's requests need the operator's identity; every other command only reads.
  o.identity = !a.identity.empty() ? a.identity : a.command == "pub" ? "hfv-operator" : "hfv-monitor";
  o.listener = listener;
  return o;
}

// ----------------------------------------------------------------- list

class Discovery : public fdds::DomainParticipantListener {
 public:
  struct Endpoint {
    std::string topic, type;
    Prefix participant{};
    bool writer = false;
    std::string qos;  ///< reliability, durability, deadline, liveliness as discovered
  };
  struct Peer {
    std::string name, host, pid, addresses;
  };
  void on_participant_discovery(fdds::DomainParticipant*, rtps::ParticipantDiscoveryInfo&& info) override {
    std::lock_guard<std::mutex> lock(mutex_);
    const Prefix p = ToPrefix(info.info.m_guid.guidPrefix);
    if (info.status == rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT ||
        info.status == rtps::ParticipantDiscoveryInfo::CHANGED_QOS_PARTICIPANT) {
      participants_[p] = info.info.m_participantName.to_string();
      Peer peer;
      peer.name = participants_[p];
      peer.host = dds::AnnouncedProperty(info.info, dds::kHostProperty);
      peer.pid = dds::AnnouncedProperty(info.info, dds::kPidProperty);
      std::set<std::string> addresses;
      for (const auto& l : info.info.metatraffic_locators.unicast) addresses.insert(rtps::IPLocator::toIPv4string(l));
      for (const auto& a : addresses) peer.addresses += (peer.addresses.empty() ? "" : ",") + a;
      peers_[p] = peer;
    } else {
      participants_.erase(p);
      peers_.erase(p);
    }
  }
  void on_subscriber_discovery(fdds::DomainParticipant*, rtps::ReaderDiscoveryInfo&& info) override {
    Add(info.info.guid(), info.info.topicName().to_string(), info.info.typeName().to_string(), false,
        info.status == rtps::ReaderDiscoveryInfo::REMOVED_READER, QosText(info.info.m_qos));
  }
  void on_publisher_discovery(fdds::DomainParticipant*, rtps::WriterDiscoveryInfo&& info) override {
    Add(info.info.guid(), info.info.topicName().to_string(), info.info.typeName().to_string(), true,
        info.status == rtps::WriterDiscoveryInfo::REMOVED_WRITER, QosText(info.info.m_qos));
  }
  std::map<Prefix, Peer> Peers() {
    std::lock_guard<std::mutex> lock(mutex_);
    return peers_;
  }
  std::map<Prefix, std::string> Participants() {
    std::lock_guard<std::mutex> lock(mutex_);
    return participants_;
  }
  std::map<std::string, Endpoint> Endpoints() {
    std::lock_guard<std::mutex> lock(mutex_);
    return endpoints_;
  }
  static Prefix ToPrefix(const rtps::GuidPrefix_t& g) {
    Prefix p;
    std::copy(std::begin(g.value), std::end(g.value), p.begin());
    return p;
  }

 private:
  template <class Q>
  static std::string QosText(const Q& q) {
    std::ostringstream o;
    o << (q.m_reliability.kind == fdds::RELIABLE_RELIABILITY_QOS ? "reliable" : "best-effort") << ", ";
    switch (q.m_durability.kind) {
      case fdds::VOLATILE_DURABILITY_QOS: o << "volatile"; break;
      case fdds::TRANSIENT_LOCAL_DURABILITY_QOS: o << "transient-local"; break;
      case fdds::TRANSIENT_DURABILITY_QOS: o << "transient"; break;
      default: o << "persistent"; break;
    }
    const auto& d = q.m_deadline.period;
    if (d != eprosima::fastrtps::c_TimeInfinite) o << ", deadline " << d.to_ns() / 1000000.0 << " ms";
    o << ", liveliness "
      << (q.m_liveliness.kind == fdds::AUTOMATIC_LIVELINESS_QOS            ? "automatic"
          : q.m_liveliness.kind == fdds::MANUAL_BY_PARTICIPANT_LIVELINESS_QOS ? "manual-by-participant"
                                                                           : "manual-by-topic");
    if (q.m_liveliness.lease_duration != eprosima::fastrtps::c_TimeInfinite) {
      o << " " << q.m_liveliness.lease_duration.to_ns() / 1000000.0 << " ms";
    }
    return o.str();
  }
  void Add(const rtps::GUID_t& guid, const std::string& topic, const std::string& type, bool writer, bool removed,
           std::string qos) {
    std::ostringstream key;
    key << guid;
    std::lock_guard<std::mutex> lock(mutex_);
    if (removed) {
      endpoints_.erase(key.str());
    } else {
      endpoints_[key.str()] = {topic, type, ToPrefix(guid.guidPrefix), writer, std::move(qos)};
    }
  }
  std::mutex mutex_;
  std::map<Prefix, std::string> participants_;
  std::map<Prefix, Peer> peers_;
  std::map<std::string, Endpoint> endpoints_;
};

int List(const Args& args) {
  Discovery discovery;
  dds::Participant participant(Options(args, &discovery));
  // With the default (all) status mask a participant listener swallows its readers' data-available events
  // (on_data_on_readers); discovery callbacks do not depend on the mask.
  participant.get()->set_listener(&discovery, fdds::StatusMask::none());
  const Prefix own = Discovery::ToPrefix(participant.get()->guid().guidPrefix);
  // pids: from hfv/heartbeat, by the writing participant
  Inbox inbox;
  auto tap = wire::MakeTap(participant, *wire::FindTopic(dds::topics::kHeartbeat), 0, 256, inbox.Handler());
  std::map<Prefix, std::pair<std::string, long>> heartbeat;  // participant -> service, pid
  const double duration = args.duration_s >= 0 ? args.duration_s : 2.0;
  const auto until = Clock::now() + std::chrono::duration<double>(duration);
  while (Clock::now() < until && !service::StopRequested()) {
    for (const RawSample& s : inbox.Take()) {
      const auto f = Fields(*wire::FindTopic(dds::topics::kHeartbeat), s);
      heartbeat[s.writer_participant] = {f.at("service").text, static_cast<long>(f.at("pid").number)};
    }
    service::SleepUnlessStopped(std::chrono::milliseconds(50));
  }
  tap.reset();
  const auto participants = discovery.Participants();
  auto who = [&](const Prefix& p) {
    std::string name = "?";
    auto it = participants.find(p);
    if (it != participants.end()) name = it->second;
    auto hb = heartbeat.find(p);
    if (hb != heartbeat.end()) name += "(pid " + std::to_string(hb->second.second) + ")";
    return name;
  };
  struct Row {
    std::string type;
    std::map<std::string, int> writers, readers;
  };
  std::map<std::string, Row> topics;
  for (const auto& [guid, e] : discovery.Endpoints()) {
    if (e.participant == own) continue;
    Row& r = topics[e.topic];
    r.type = e.type;
    (e.writer ? r.writers : r.readers)[who(e.participant)]++;
  }
  auto join = [](const std::map<std::string, int>& m) {
    std::string s;
    for (const auto& [n, k] : m) s += (s.empty() ? "" : ", ") + n + (k > 1 ? " x" + std::to_string(k) : "");
    return s.empty() ? std::string("-") : s;
  };
  std::printf("participants (%zu):\n", participants.size());
  for (const auto& [p, name] : participants) std::printf("  %s\n", who(p).c_str());
  std::printf("topics (%zu):\n", topics.size());
  for (const auto& [topic, r] : topics) {
    std::printf("  %-24s %-28s writers: %s | readers: %s\n", topic.c_str(), r.type.c_str(), join(r.writers).c_str(),
                join(r.readers).c_str());
  }
  std::fflush(stdout);
  return topics.empty() ? 1 : 0;
}

// ----------------------------------------------------------------- info

int Info(const Args& args) {
  const TopicSpec& spec = *wire::FindTopic(args.topic);
  Discovery discovery;
  dds::Participant participant(Options(args, &discovery));
  participant.get()->set_listener(&discovery, fdds::StatusMask::none());
  const Prefix own = Discovery::ToPrefix(participant.get()->guid().guidPrefix);
  const double duration = args.duration_s >= 0 ? args.duration_s : 2.0;
  service::SleepUnlessStopped(std::chrono::milliseconds(static_cast<int64_t>(duration * 1000)));
  const auto peers = discovery.Peers();
  auto who = [&](const Prefix& p) {
    auto it = peers.find(p);
    if (it == peers.end()) return std::string("? (participant not discovered)");
    const auto& x = it->second;
    return x.name + " (pid " + (x.pid.empty() ? "?" : x.pid) + ", host " + (x.host.empty() ? "?" : x.host) +
           (x.addresses.empty() ? "" : ", " + x.addresses) + ")";
  };
  std::printf("topic: %s\ntype: %s\nQoS class: %s (profile %s)\n", spec.topic.c_str(), spec.type_name.c_str(),
              dds::QosClassName(spec.qos), dds::QosProfileName(args.clock, spec.qos).c_str());
  int writers = 0, readers = 0;
  std::string wtext, rtext;
  for (const auto& [guid, e] : discovery.Endpoints()) {
    if (e.topic != spec.topic || e.participant == own) continue;
    std::string line = "  " + who(e.participant) + "\n      " + e.qos + (e.type != spec.type_name ? "  TYPE " + e.type : "") + "\n";
    (e.writer ? wtext : rtext) += line;
    (e.writer ? writers : readers)++;
  }
  std::printf("writers (%d):\n%s", writers, wtext.c_str());
  std::printf("readers (%d):\n%s", readers, rtext.c_str());
  std::fflush(stdout);
  return writers + readers > 0 ? 0 : 1;
}

// ----------------------------------------------------------------- bw

int Bw(const Args& args) {
  dds::Participant participant(Options(args));
  const TopicSpec& spec = *wire::FindTopic(args.topic);
  std::mutex m;
  uint64_t n = 0, bytes = 0, window_n = 0, window_bytes = 0, max_size = 0;
  auto tap = wire::MakeTap(participant, spec, 0, 256, [&](RawSample&& s) {
    std::lock_guard<std::mutex> lock(m);
    ++n;
    ++window_n;
    bytes += s.cdr.size();
    window_bytes += s.cdr.size();
    max_size = std::max<uint64_t>(max_size, s.cdr.size());
  });
  const auto start = Clock::now();
  auto last = start;
  auto line = [&](const char* what, double seconds, uint64_t k, uint64_t b) {
    std::printf("%s%s: %.1f KB/s  mean %.0f B  max %" PRIu64 " B  n=%" PRIu64 " over %.2f s\n", what,
                spec.topic.c_str(), seconds > 0 ? static_cast<double>(b) / 1000.0 / seconds : 0.0,
                k > 0 ? static_cast<double>(b) / static_cast<double>(k) : 0.0, max_size, k, seconds);
    std::fflush(stdout);
  };
  Loop(args, std::chrono::milliseconds(10), [&] {
    std::lock_guard<std::mutex> lock(m);
    if (Clock::now() - last >= std::chrono::seconds(1)) {
      line("", std::chrono::duration<double>(Clock::now() - last).count(), window_n, window_bytes);
      window_n = 0;
      window_bytes = 0;
      last = Clock::now();
    }
    return args.count < 0 || static_cast<long>(n) < args.count;
  });
  tap.reset();
  line("final ", std::chrono::duration<double>(Clock::now() - start).count(), n, bytes);
  return n > 0 ? 0 : 1;
}

// ----------------------------------------------------------------- pub

/// Asks on the terminal; false without a terminal (scripts pass --yes).
bool Confirm(const Args& args, const std::string& what) {
  if (args.yes) return true;
  if (isatty(STDIN_FILENO) == 0) {
    std::fprintf(stderr, "hfv-monitor: '%s' moves the arm: confirm on a terminal or pass --yes\n", args.topic.c_str());
    return false;
  }
  std::fprintf(stderr, "%s on domain %d%s? [y/N] ", what.c_str(), args.domain,
               args.rig.empty() ? "" : (" rig " + args.rig).c_str());
  std::fflush(stderr);
  char answer[16] = {};
  if (std::fgets(answer, sizeof answer, stdin) == nullptr) return false;
  return answer[0] == 'y' || answer[0] == 'Y';
}

template <class PST>
int Send(const Args& args, const dds::Topic<PST>& table_topic, typename PST::type& sample, const std::string& what) {
  dds::Participant participant(Options(args));
  dds::Writer<PST> writer(participant, table_topic);
  const char* topic = table_topic.name;
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(args.timeout_s * 1000));
  if (!writer.WaitForMatched(1, timeout)) {
    std::fprintf(stderr, "hfv-monitor: no reader of %s on domain %d within %.1f s (is %s running?)\n", topic,
                 args.domain, args.timeout_s, std::string(topic) == dds::topics::kForceTare.name ? "hfv-force" : "hfv-supervisor");
    return 1;
  }
  if (!writer.Write(sample)) {
    std::fprintf(stderr, "hfv-monitor: writing %s failed\n", topic);
    return 1;
  }
  // hfv/operator has several readers (the supervisor; for clear-commander hfv-sim, hfv-controller, hfv-ik), which
  // may match at different times: the writer stays until the matched count has been the same for 1 s (state QoS
  // is transient-local: a reader that matches late still gets the sample), then waits for every one's ack.
  {
    const auto until = std::chrono::steady_clock::now() + timeout;
    int last = writer.counters().matched.load(), stable = 0;
    while (stable < 10 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      const int now = writer.counters().matched.load();
      stable = now == last ? stable + 1 : 0;
      last = now;
    }
  }
  eprosima::fastrtps::Duration_t wait(static_cast<int32_t>(args.timeout_s), 0);
  const bool acked = writer.get()->wait_for_acknowledgments(wait) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK;
  std::printf("%s: %s %d reader(s) of %s\n", what.c_str(), acked ? "acknowledged by" : "NOT acknowledged, sent to",
              writer.counters().matched.load(), topic);
  std::fflush(stdout);
  return acked ? 0 : 1;
}

int Pub(const Args& args) {
  const uint64_t request_id = static_cast<uint64_t>(wire::WallNowNs());  // increasing across invocations
  if (args.topic == "tare") {
    msg::ForceTare tare;
    dds::Stamp(tare, 0, wire::SteadyNowNs());
    tare.request_id(request_id);
    return Send<msg::ForceTarePubSubType>(args, dds::topics::kForceTare, tare,
                                          "tare (request " + std::to_string(request_id) + ")");
  }
  static const std::map<std::string, uint32_t> kActions = {{"pause", msg::OPERATOR_PAUSE},
                                                            {"resume", msg::OPERATOR_RESUME},
                                                            {"skip", msg::OPERATOR_SKIP_SPOT},
                                                            {"abort", msg::OPERATOR_ABORT},
                                                            {"clear-commander", msg::OPERATOR_CLEAR_COMMANDER}};
  const uint32_t action = kActions.at(args.topic);
  msg::OperatorCommand c;
  dds::Stamp(c, 0, wire::SteadyNowNs());
  c.action(action);
  c.request_id(request_id);
  char host[64] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  const std::string origin = "hfv-monitor@" + std::string(host) + " pid " + std::to_string(getpid());
  std::snprintf(c.origin().data(), c.origin().size(), "%s", origin.c_str());
  return Send<msg::OperatorCommandPubSubType>(args, dds::topics::kOperator, c,
                                              args.topic + " (request " + std::to_string(request_id) + ")");
}

/// The running system's clock mode: hfv/clock's `mode`, read with the realtime (best-effort) status profile,
/// which matches the clock's writer in either mode. Empty when no clock arrives within `wait`.
std::string DetectClock(const Args& args, std::chrono::milliseconds wait) {
  Args probe = args;
  probe.clock = "realtime";
  dds::Participant participant(Options(probe));
  Inbox inbox;
  auto tap = wire::MakeTap(participant, *wire::FindTopic(dds::topics::kClock), 0, 16, inbox.Handler());
  const auto until = Clock::now() + wait;
  while (Clock::now() < until && !service::StopRequested()) {
    for (const RawSample& s : inbox.Take()) {
      const auto f = Fields(*wire::FindTopic(dds::topics::kClock), s);
      return f.at("mode").number == msg::CLOCK_MODE_LOCKSTEP ? "lockstep" : "realtime";
    }
    service::SleepUnlessStopped(std::chrono::milliseconds(20));
  }
  return "";
}

// ----------------------------------------------------------------- echo

/// "position[3]" -> ("position", true); consecutive elements of one array print on one line.
std::string ArrayBase(const std::string& path) {
  if (path.empty() || path.back() != ']') return "";
  const size_t open = path.rfind('[');
  return open == std::string::npos ? "" : path.substr(0, open);
}

void PrintSample(const TopicSpec& spec, const RawSample& s, bool csv, bool& csv_header_done) {
  const auto fields = mcap::DecodeCdr(Idl(), spec.type_name, s.cdr.data(), s.cdr.size());
  if (csv) {
    if (!csv_header_done) {
      std::printf("recv_steady_ns");
      for (const auto& f : fields) std::printf(",%s", f.path.c_str());
      std::printf("\n");
      csv_header_done = true;
    }
    std::printf("%" PRId64, s.received_steady_ns);
    for (const auto& f : fields) {
      if (f.is_string) {
        std::printf(",\"%s\"", f.text.c_str());
      } else {
        std::printf(",%s", f.text.c_str());
      }
    }
    std::printf("\n");
    return;
  }
  std::printf("--- %s (%s)\n", spec.topic.c_str(), spec.type_name.c_str());
  for (size_t i = 0; i < fields.size();) {
    const std::string base = ArrayBase(fields[i].path);
    if (!base.empty() && !fields[i].is_string) {
      std::string line = base + ": [";
      size_t j = i;
      for (; j < fields.size() && ArrayBase(fields[j].path) == base; ++j) line += (j > i ? ", " : "") + fields[j].text;
      std::printf("%s]\n", line.c_str());
      i = j;
    } else {
      std::printf(fields[i].is_string ? "%s: \"%s\"\n" : "%s: %s\n", fields[i].path.c_str(), fields[i].text.c_str());
      ++i;
    }
  }
}

int Echo(const Args& args) {
  dds::Participant participant(Options(args));
  const TopicSpec& spec = *wire::FindTopic(args.topic);
  Inbox inbox;
  auto tap = wire::MakeTap(participant, spec, 0, 256, inbox.Handler());
  long printed = 0;
  bool header_done = false;
  Loop(args, std::chrono::milliseconds(5), [&] {
    for (const RawSample& s : inbox.Take()) {
      if (args.count >= 0 && printed >= args.count) break;
      PrintSample(spec, s, args.csv, header_done);
      ++printed;
    }
    std::fflush(stdout);
    return args.count < 0 || printed < args.count;
  });
  return printed > 0 ? 0 : 1;
}

// ----------------------------------------------------------------- hz, delay

struct Stats {
  double mean = 0, stddev = 0, min = 0, max = 0;
};
Stats Describe(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (double x : v) s.stddev += (x - s.mean) * (x - s.mean);
  s.stddev = std::sqrt(s.stddev / static_cast<double>(v.size()));
  return s;
}
double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())) - 1));
  return v[i];
}

int Hz(const Args& args) {
  dds::Participant participant(Options(args));
  const TopicSpec& spec = *wire::FindTopic(args.topic);
  std::mutex m;
  std::vector<int64_t> times;
  // The filter sees every sample before it would be copied: timing without serialising images.
  auto tap = wire::MakeTap(participant, spec, 0, 256, [](RawSample&&) {}, [&](uint64_t) {
    std::lock_guard<std::mutex> lock(m);
    times.push_back(wire::SteadyNowNs());
    return false;
  });
  auto report = [&](bool final_line) {
    std::lock_guard<std::mutex> lock(m);
    std::vector<double> periods;
    for (size_t i = 1; i < times.size(); ++i) periods.push_back(static_cast<double>(times[i] - times[i - 1]) * 1e-6);
    const Stats s = Describe(periods);
    if (periods.empty()) {
      std::printf("%s: %zu samples\n", spec.topic.c_str(), times.size());
    } else {
      std::printf("%s%s: rate %.2f Hz  period min %.3f ms max %.3f ms mean %.3f ms  jitter (std) %.3f ms  n=%zu\n",
                  final_line ? "final " : "", spec.topic.c_str(), 1000.0 / s.mean, s.min, s.max, s.mean, s.stddev,
                  times.size());
    }
    std::fflush(stdout);
  };
  auto last_report = Clock::now();
  Loop(args, std::chrono::milliseconds(10), [&] {
    if (Clock::now() - last_report >= std::chrono::seconds(1)) {
      report(false);
      last_report = Clock::now();
    }
    std::lock_guard<std::mutex> lock(m);
    return args.count < 0 || static_cast<long>(times.size()) < args.count;
  });
  tap.reset();
  report(true);
  return times.size() >= 2 ? 0 : 1;
}

int Delay(const Args& args) {
  dds::Participant participant(Options(args));
  const TopicSpec& spec = *wire::FindTopic(args.topic);
  Inbox inbox;
  auto tap = wire::MakeTap(participant, spec, 0, 256, inbox.Handler());
  const bool lockstep = args.clock == "lockstep";
  std::vector<double> delays_ms;
  Loop(args, std::chrono::milliseconds(10), [&] {
    for (const RawSample& s : inbox.Take()) {
      const int64_t d = lockstep ? s.received_wall_ns - s.source_timestamp_ns : s.received_steady_ns - s.stamp_ns;
      delays_ms.push_back(static_cast<double>(d) * 1e-6);
    }
    return args.count < 0 || static_cast<long>(delays_ms.size()) < args.count;
  });
  std::printf("%s: delay %s -> reception over %zu samples: p50 %.3f ms  p90 %.3f ms  p99 %.3f ms  max %.3f ms\n",
              spec.topic.c_str(), lockstep ? "(DDS source timestamp)" : "(header.stamp_ns, CLOCK_MONOTONIC)",
              delays_ms.size(), Percentile(delays_ms, 0.5), Percentile(delays_ms, 0.9), Percentile(delays_ms, 0.99),
              delays_ms.empty() ? 0.0 : *std::max_element(delays_ms.begin(), delays_ms.end()));
  std::fflush(stdout);
  return delays_ms.empty() ? 1 : 0;
}

// ----------------------------------------------------------------- status

const char* Name(const std::vector<const char*>& names, double v) {
  const size_t i = static_cast<size_t>(v);
  return v >= 0 && i < names.size() ? names[i] : "?";
}
// A decoded enum field (its value as a number) by a name function of enums/wire_enums.hpp; "?" outside uint32.
const char* WireName(const char* (*name_of)(std::uint32_t), double v) {
  return v >= 0 && v < 4294967296.0 ? name_of(static_cast<std::uint32_t>(v)) : "?";
}
// The spots as the status screen shows them: the two that need the operator's eye in capitals.
const std::vector<const char*> kSpot = {"pending", "TARGET", "done", "FAILED"};

int Status(const Args& args) {
  dds::Participant participant(Options(args));
  Inbox inbox;
  const std::vector<std::string> decoded = {dds::topics::kTaskState, dds::topics::kControlStatus,
                                            dds::topics::kHeartbeat, dds::topics::kSimStatus};
  const std::vector<std::string> rated = {dds::topics::kMeasuredJs, dds::topics::kImage,    dds::topics::kFeatures,
                                          dds::topics::kMeasuredCf, dds::topics::kServoCp,  dds::topics::kServoJp,
                                          dds::topics::kControlStatus};
  std::vector<std::unique_ptr<wire::Tap>> taps;
  for (size_t i = 0; i < decoded.size(); ++i) {
    taps.push_back(wire::MakeTap(participant, *wire::FindTopic(decoded[i]), i, 256, inbox.Handler()));
  }
  std::vector<std::unique_ptr<wire::Tap>> rate_taps;
  for (const auto& t : rated) {
    rate_taps.push_back(wire::MakeTap(participant, *wire::FindTopic(t), 100, 256, [](RawSample&&) {},
                                        [](uint64_t) { return false; }));
  }
  std::map<std::string, mcap::CdrField> task, control, sim;
  struct Service {
    std::map<std::string, mcap::CdrField> last;
    int64_t seen_ns = 0;
    long pid = 0;
    int restarts = 0;
  };
  std::map<std::string, Service> services;
  std::vector<uint64_t> last_counts(rate_taps.size(), 0);
  auto last_frame = Clock::now();
  long frames = 0;
  const bool ansi = !args.plain;
  auto colour = [&](const char* c, const std::string& s) { return ansi ? std::string(c) + s + "\033[0m" : s; };
  Loop(args, std::chrono::milliseconds(args.period_ms), [&] {
    for (const RawSample& s : inbox.Take()) {
      const TopicSpec& spec = *wire::FindTopic(decoded[s.tap_id]);
      auto f = Fields(spec, s);
      if (s.tap_id == 0) task = std::move(f);
      if (s.tap_id == 1) control = std::move(f);
      if (s.tap_id == 3) sim = std::move(f);
      if (s.tap_id == 2) {
        Service& sv = services[f.at("service").text];
        const long pid = static_cast<long>(f.at("pid").number);
        if (sv.pid != 0 && pid != sv.pid) sv.restarts++;
        sv.pid = pid;
        sv.seen_ns = s.received_steady_ns;
        sv.last = std::move(f);
      }
    }
    const double dt = std::chrono::duration<double>(Clock::now() - last_frame).count();
    last_frame = Clock::now();
    std::string out = ansi ? "\033[H\033[2J" : "";
    char line[512];
    std::snprintf(line, sizeof line, "hfv status  domain %d (%s)  frame %ld\n", args.domain, args.clock.c_str(), frames);
    out += line;
    if (task.empty()) {
      out += "task: no hfv/task_state yet\n";
    } else {
      std::snprintf(line, sizeof line, "task: phase %s  spot %s  done %s/%s  failed %s\n",
                    WireName(enums::TaskPhaseName, task["phase"].number), task["current_spot"].text.c_str(),
                    task["done_count"].text.c_str(), task["spot_count"].text.c_str(), task["failed_count"].text.c_str());
      out += line;
      out += "spots:";
      for (int i = 0; i < static_cast<int>(task["spot_count"].number) && i < 8; ++i) {
        const double st = task["spots[" + std::to_string(i) + "]"].number;
        const std::string label = "[" + std::to_string(i) + " " + Name(kSpot, st) + "]";
        out += " " + (st == msg::SPOT_DONE ? colour("\033[32m", label)
                                           : st == msg::SPOT_TARGET || st == msg::SPOT_FAILED ? colour("\033[31m", label)
                                                                                              : label);
      }
      out += "\n";
    }
    if (control.empty()) {
      out += "control: no hfv/control_status yet\n";
    } else {
      std::snprintf(line, sizeof line,
                    "control: mode %s  target %s  force %.3f N (error %.3f N)  servo error %.3f px  %s%s\n",
                    WireName(enums::ControlModeName, control["mode"].number), control["target_spot"].text.c_str(),
                    control["force_n"].number, control["force_error_n"].number, control["servo_error_px_rms"].number,
                    control["in_contact"].text == "true" ? "contact " : "",
                    control["holding"].text == "true" ? ("HOLD reason " + control["hold_reason"].text).c_str() : "");
      out += line;
    }
    if (!sim.empty()) {
      std::snprintf(line, sizeof line, "sim: tick %s  real-time factor %.2f  %s  holds %s  slips %s  rejected %s\n",
                    sim["header.tick"].text.c_str(), sim["real_time_factor"].number,
                    sim["holding"].text == "true" ? "HOLDING" : "running", sim["holds"].text.c_str(),
                    sim["realtime_slips"].text.c_str(), sim["commands_rejected_non_finite"].text.c_str());
      out += line;
    }
    out += "services:\n";
    const int64_t now = wire::SteadyNowNs();
    for (auto& [name, sv] : services) {
      const double age = static_cast<double>(now - sv.seen_ns) * 1e-9;
      const std::string state = age > 3.0 ? "SILENT" : WireName(enums::ServiceStateName, sv.last["state"].number);
      std::snprintf(line, sizeof line,
                    "  %-12s %-9s pid %-7ld ticks %-8s deadline misses %-5s bad %-5s rejected %-5s restarts %d  (%.1f s ago)\n",
                    name.c_str(), state.c_str(), sv.pid, sv.last["ticks"].text.c_str(),
                    sv.last["deadline_misses"].text.c_str(), sv.last["bad_samples"].text.c_str(),
                    sv.last["rejected_commands"].text.c_str(), sv.restarts, age);
      out += state == "ACTIVE" ? line : colour("\033[33m", line);
    }
    if (services.empty()) out += "  no hfv/heartbeat yet\n";
    out += "rates:";
    uint64_t misses = 0;
    for (size_t i = 0; i < rate_taps.size(); ++i) {
      const uint64_t n = rate_taps[i]->Received();
      std::snprintf(line, sizeof line, " %s %.1f Hz", rated[i].c_str(), frames == 0 ? 0.0 : static_cast<double>(n - last_counts[i]) / dt);
      out += line;
      last_counts[i] = n;
      misses += rate_taps[i]->DeadlineMisses();
    }
    std::snprintf(line, sizeof line, "\nmonitor's own readers: %" PRIu64 " deadline misses\n", misses);
    out += line;
    std::fputs(out.c_str(), stdout);
    std::fflush(stdout);
    ++frames;
    return args.count < 0 || frames < args.count;
  });
  return 0;
}

}  // namespace

int Main(const std::vector<std::string>& argv) {
  Args args;
  try {
    args = Parse(argv);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "hfv-monitor: %s\n%s", e.what(), kUsage);
    return 2;
  }
  if (args.command == "help") {
    std::fputs(kUsage, stdout);
    return 0;
  }
  // A motion request is confirmed before anything else (no DDS traffic for a refused one).
  if (args.command == "pub" && kQuestions.count(args.topic) > 0 && !Confirm(args, kQuestions.at(args.topic))) {
    return 2;
  }
  service::InstallStopHandlers();
  try {
    if (!args.clock_given) {
      const std::string found = DetectClock(args, std::chrono::milliseconds(2000));
      if (!found.empty()) {
        args.clock = found;
        // Said where it matters (an operator's request, a QoS listing); quiet for output that scripts parse.
        if (args.command == "pub" || args.command == "info") {
          std::fprintf(stderr, "hfv-monitor: domain %d, clock mode %s (from hfv/clock)\n", args.domain, found.c_str());
        }
      } else {
        std::fprintf(stderr, "hfv-monitor: no hfv/clock on domain %d within 2 s: clock mode realtime (--clock to set)\n",
                     args.domain);
      }
    }
    if (args.command == "list") return List(args);
    if (args.command == "info") return Info(args);
    if (args.command == "bw") return Bw(args);
    if (args.command == "pub") return Pub(args);
    if (args.command == "echo") return Echo(args);
    if (args.command == "hz") return Hz(args);
    if (args.command == "delay") return Delay(args);
    return Status(args);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-monitor: %s\n", e.what());
    return 1;
  }
}

}  // namespace hfv::monitor
