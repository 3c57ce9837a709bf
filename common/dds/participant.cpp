#include "dds/participant.hpp"

#include <algorithm>

#include <sys/stat.h>
#include <unistd.h>

#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/rtps/attributes/ServerAttributes.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastdds/rtps/transport/test_UDPv4TransportDescriptor.h>
#include <fastrtps/attributes/PublisherAttributes.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <random>
#include <fstream>
#include <set>

#include "dds/local_bus.hpp"
#include "dds/topics.hpp"

namespace hfv::dds {

namespace fdds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

const char* QosClassName(QosClass c) {
  switch (c) {
    case QosClass::kSensor: return "sensor";
    case QosClass::kCommand: return "command";
    case QosClass::kState: return "state";
    case QosClass::kStatus: return "status";
    case QosClass::kImage: return "image";
  }
  return "status";
}

std::string QosProfileName(const std::string& clock_mode, QosClass c) {
  return clock_mode + "." + QosClassName(c);
}

std::string RigPartition(const std::string& rig) { return rig.empty() ? std::string() : "hfv.rig." + rig; }

bool IsValidRigId(const std::string& rig) {
  for (const char c : rig) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
    if (!ok) return false;
  }
  return true;
}

bool IsIpv4Address(const std::string& s) {
  int parts = 0;
  size_t i = 0;
  while (i <= s.size()) {
    size_t j = i;
    int value = 0;
    while (j < s.size() && s[j] >= '0' && s[j] <= '9' && j - i < 3) value = value * 10 + (s[j++] - '0');
    if (j == i || value > 255) return false;
    ++parts;
    if (j == s.size()) return parts == 4;
    if (s[j] != '.') return false;
    i = j + 1;
  }
  return false;
}

bool ParseIpv4Endpoint(const std::string& s, std::string* ip, uint32_t* port) {
  const auto colon = s.rfind(':');
  if (colon == std::string::npos || !IsIpv4Address(s.substr(0, colon))) return false;
  const std::string digits = s.substr(colon + 1);
  if (digits.empty() || digits.size() > 5 || digits.find_first_not_of("0123456789") != std::string::npos) return false;
  const long value = std::strtol(digits.c_str(), nullptr, 10);
  if (value < 1 || value > 65535) return false;
  *ip = s.substr(0, colon);
  *port = static_cast<uint32_t>(value);
  return true;
}

std::string DefaultProfilesFile() {
  if (const char* env = std::getenv("HFV_DDS_PROFILES"); env != nullptr && *env != '\0') return env;
  return std::string(HFV_SOURCE_DIR) + "/configs/dds/hfv_profiles.xml";
}

std::string DefaultSecurityDir() { return std::string(HFV_SOURCE_DIR) + "/runs/live/pki"; }

std::string ResolveSecurityDir(const std::string& flag) {
  std::string value = flag;
  if (value.empty()) {
    const char* env = std::getenv("HFV_SECURITY");
    value = env != nullptr && *env != '\0' ? env : DefaultSecurityDir();
  }
  return value == "off" ? std::string() : value;
}

void LoadProfiles(const std::string& file) {
  static std::mutex mutex;
  static std::set<std::string> loaded;
  std::lock_guard<std::mutex> lock(mutex);
  if (loaded.count(file) != 0) return;
  if (!std::ifstream(file).good()) {
    throw DdsError("DDS profiles file '" + file + "' cannot be read");
  }
  if (fdds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK) {
    throw DdsError("DDS profiles file '" + file + "' is not a valid Fast DDS XML profiles file");
  }
  loaded.insert(file);
}

SecurityFiles CheckSecurityFiles(const std::string& dir, const std::string& identity) {
  if (identity.empty() || identity.find_first_of("/ \t") != std::string::npos) {
    throw DdsError("DDS Security identity '" + identity + "': expected a name such as hfv-sim");
  }
  struct stat st {};
  if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    throw DdsError("DDS Security folder '" + dir + "' does not exist (make it with deploy/pki --out " + dir +
                   ", or turn security off with --security off)");
  }
  SecurityFiles f;
  f.ca_cert = dir + "/ca.cert.pem";
  f.governance = dir + "/governance.smime";
  f.cert = dir + "/" + identity + ".cert.pem";
  f.key = dir + "/" + identity + ".key.pem";
  f.permissions = dir + "/" + identity + ".permissions.smime";
  for (const std::string* file : {&f.ca_cert, &f.governance, &f.cert, &f.key, &f.permissions}) {
    if (!std::ifstream(*file).good()) {
      throw DdsError("DDS Security file '" + *file + "' cannot be read" +
                     (file == &f.cert ? " (no identity '" + identity + "' in " + dir + ")" : std::string()));
    }
  }
  if (stat(f.key.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw DdsError("DDS Security private key '" + f.key + "' has mode " + mode +
                   ": it must be readable by its owner only (chmod 600)");
  }
  for (const std::string* file : {&f.governance, &f.permissions}) {
    std::ifstream in(*file);
    std::string first, second;
    std::getline(in, first);
    std::getline(in, second);
    if (first.rfind("MIME-Version:", 0) != 0 || second.find("multipart/signed") == std::string::npos) {
      throw DdsError("DDS Security document '" + *file +
                     "' is not S/MIME-signed (sign it with `openssl smime -sign -text`, as deploy/pki does)");
    }
  }
  return f;
}

void AddSecurityProperties(const SecurityFiles& f, fdds::DomainParticipantQos& qos) {
  auto& p = qos.properties().properties();
  auto add = [&p](const char* name, const std::string& value) { p.emplace_back(std::string(name), value); };
  // Fast DDS 2.9 takes "file://" followed by the path as given to fopen: make it absolute.
  auto uri = [](const std::string& file) { return "file://" + std::filesystem::absolute(file).string(); };
  add("dds.sec.auth.plugin", "builtin.PKI-DH");
  add("dds.sec.auth.builtin.PKI-DH.identity_ca", uri(f.ca_cert));
  add("dds.sec.auth.builtin.PKI-DH.identity_certificate", uri(f.cert));
  add("dds.sec.auth.builtin.PKI-DH.private_key", uri(f.key));
  add("dds.sec.access.plugin", "builtin.Access-Permissions");
  add("dds.sec.access.builtin.Access-Permissions.permissions_ca", uri(f.ca_cert));
  add("dds.sec.access.builtin.Access-Permissions.governance", uri(f.governance));
  add("dds.sec.access.builtin.Access-Permissions.permissions", uri(f.permissions));
  add("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

namespace {

using GuidPrefixBytes = std::array<uint8_t, 12>;

// What this process's participants discovered of their peers: the announced process id by GUID prefix.
struct PeerDirectory {
  std::mutex mutex;
  std::map<GuidPrefixBytes, long> pids;
};
PeerDirectory& Peers() {
  static PeerDirectory directory;
  return directory;
}

// A participant's listener that keeps every peer's announced process id while it is known (StatusMask::none: no
// entity status comes here, so every reader's and writer's own listener still gets its data and events).
class PeerListener final : public fdds::DomainParticipantListener {
 public:
  void on_participant_discovery(fdds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using Info = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    GuidPrefixBytes prefix{};
    for (size_t i = 0; i < prefix.size(); ++i) prefix[i] = info.info.m_guid.guidPrefix.value[i];
    PeerDirectory& peers = Peers();
    std::lock_guard<std::mutex> lock(peers.mutex);
    if (info.status == Info::DISCOVERED_PARTICIPANT || info.status == Info::CHANGED_QOS_PARTICIPANT) {
      const std::string value = AnnouncedProperty(info.info, kPidProperty);
      char* end = nullptr;
      const long pid = std::strtol(value.c_str(), &end, 10);
      if (end != value.c_str() && *end == '\0' && pid > 0) peers.pids[prefix] = pid;
    } else if (info.status == Info::REMOVED_PARTICIPANT || info.status == Info::DROPPED_PARTICIPANT) {
      peers.pids.erase(prefix);
    }
  }
};

}  // namespace

std::string AnnouncedProperty(const eprosima::fastrtps::rtps::ParticipantProxyData& data, const char* name) {
  for (auto it = data.m_properties.begin(); it != data.m_properties.end(); ++it) {
    if (it->first() == name) return it->second();
  }
  return "";
}

long AnnouncedPid(const std::array<uint8_t, 16>& guid) {
  GuidPrefixBytes prefix{};
  std::copy(guid.begin(), guid.begin() + prefix.size(), prefix.begin());
  PeerDirectory& peers = Peers();
  std::lock_guard<std::mutex> lock(peers.mutex);
  const auto it = peers.pids.find(prefix);
  return it == peers.pids.end() ? -1 : it->second;
}

Participant::Participant(const ParticipantOptions& options) : options_(options) {
  if (options_.clock_mode != "lockstep" && options_.clock_mode != "realtime") {
    throw DdsError("clock mode '" + options_.clock_mode + "': expected lockstep or realtime");
  }
  if (options_.domain_id < 0 || options_.domain_id > 232) {
    throw DdsError("DDS domain id " + std::to_string(options_.domain_id) + ": expected 0..232");
  }
  if (!IsValidRigId(options_.rig)) {
    throw DdsError("rig id '" + options_.rig + "': expected letters, digits and '_' only");
  }
  if (options_.profiles_file.empty()) options_.profiles_file = DefaultProfilesFile();
  LoadProfiles(options_.profiles_file);
  if (options_.in_process) {
    local_number_ = local::NextParticipant();
    return;
  }

  auto* factory = fdds::DomainParticipantFactory::get_instance();
  fdds::DomainParticipantQos qos;
  if (factory->get_participant_qos_from_profile(options_.participant_profile, qos) != ReturnCode_t::RETCODE_OK) {
    throw DdsError("participant profile '" + options_.participant_profile + "' not found in '" +
                   options_.profiles_file + "'");
  }
  // Never build a participant from a default-constructed QoS: it ignores the XML and binds every interface.
  if (qos.transport().use_builtin_transports) {
    throw DdsError("participant profile '" + options_.participant_profile +
                   "' enables Fast DDS's builtin transports; hfv requires the loopback-only profile "
                   "(docs/METHOD.md §Network)");
  }
  qos.name(options_.name);
  // Who runs this participant, sent with discovery (hfv-monitor info shows it): host name and pid.
  {
    char host[256] = {};
    if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
    qos.properties().properties().emplace_back(std::string(kHostProperty), std::string(host), true);
    qos.properties().properties().emplace_back(std::string(kPidProperty), std::to_string(getpid()), true);
  }
  if (!options_.host_address.empty()) PlaceOnHost(qos);
  if (options_.inject_loss_percent > 0.0) InjectLoss(qos);
  if (!options_.security_dir.empty()) {
    AddSecurityProperties(CheckSecurityFiles(options_.security_dir, options_.identity), qos);
  }
  if (options_.listener != nullptr) {
    participant_ = factory->create_participant(options_.domain_id, qos, options_.listener);
  } else {
    peer_listener_ = std::make_unique<PeerListener>();
    participant_ =
        factory->create_participant(options_.domain_id, qos, peer_listener_.get(), fdds::StatusMask::none());
  }
  if (participant_ == nullptr) {
    if (!options_.security_dir.empty()) {
      // Fast DDS says only "initialization error": name what it checked.
      throw DdsError("cannot create DDS participant on domain " + std::to_string(options_.domain_id) +
                     " with DDS Security identity '" + options_.identity + "' of " + options_.security_dir +
                     ": its certificate, permissions and governance must all be signed by that folder's " +
                     "ca.cert.pem, the permissions' subject must be the certificate's, and both be valid now " +
                     "(deploy/pki --force remakes the folder)");
    }
    throw DdsError("cannot create DDS participant on domain " + std::to_string(options_.domain_id));
  }
  fdds::PublisherQos pub_qos = fdds::PUBLISHER_QOS_DEFAULT;
  fdds::SubscriberQos sub_qos = fdds::SUBSCRIBER_QOS_DEFAULT;
  if (!options_.rig.empty()) {
    pub_qos.partition().push_back(RigPartition(options_.rig).c_str());
    sub_qos.partition().push_back(RigPartition(options_.rig).c_str());
  }
  publisher_ = participant_->create_publisher(pub_qos);
  subscriber_ = participant_->create_subscriber(sub_qos);
  if (publisher_ == nullptr || subscriber_ == nullptr) {
    factory->delete_participant(participant_);
    throw DdsError("cannot create publisher/subscriber");
  }
}

void Participant::PlaceOnHost(fdds::DomainParticipantQos& qos) const {
  namespace rtps = eprosima::fastrtps::rtps;
  auto locator = [](const std::string& address, uint32_t port) {
    if (!IsIpv4Address(address)) throw DdsError("'" + address + "': expected an IPv4 address");
    rtps::Locator_t l;
    l.kind = LOCATOR_KIND_UDPv4;
    rtps::IPLocator::setIPv4(l, address);
    l.port = port;
    return l;
  };
  // The XML's descriptor objects are shared with the profile: replace them by copies on this host's address.
  bool placed = false;
  for (auto& t : qos.transport().user_transports) {
    if (auto udp = std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(t)) {
      auto copy = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(*udp);
      copy->interfaceWhiteList = {options_.host_address};
      t = copy;
      placed = true;
    }
  }
  if (!placed) throw DdsError("participant profile '" + options_.participant_profile + "' has no UDPv4 transport");
  auto& builtin = qos.wire_protocol().builtin;
  builtin.metatrafficUnicastLocatorList.clear();
  builtin.metatrafficUnicastLocatorList.push_back(locator(options_.host_address, 0));
  builtin.initialPeersList.clear();
  if (!options_.discovery_server.empty()) {
    std::string ip;
    uint32_t port = 0;
    if (!ParseIpv4Endpoint(options_.discovery_server, &ip, &port)) {
      throw DdsError("discovery server '" + options_.discovery_server + "': expected IP:PORT");
    }
    rtps::RemoteServerAttributes server;
    server.ReadguidPrefix(rtps::DEFAULT_ROS2_SERVER_GUIDPREFIX);  // the server started with `-i 0`
    server.metatrafficUnicastLocatorList.push_back(locator(ip, port));
    builtin.discovery_config.discoveryProtocol = rtps::DiscoveryProtocol_t::CLIENT;
    builtin.discovery_config.m_DiscoveryServers.clear();
    builtin.discovery_config.m_DiscoveryServers.push_back(server);
  } else {
    if (options_.peers.empty()) throw DdsError("host address set without peers or a discovery server");
    for (const auto& peer : options_.peers) builtin.initialPeersList.push_back(locator(peer, 0));
  }
}

void Participant::InjectLoss(fdds::DomainParticipantQos& qos) {
  if (!(options_.inject_loss_percent <= 90.0)) throw DdsError("inject_loss_percent: expected 0..90");
  auto loss = std::make_shared<eprosima::fastdds::rtps::test_UDPv4TransportDescriptor>();
  uint32_t peers_range = loss->maxInitialPeersRange;
  for (const auto& t : qos.transport().user_transports) {
    if (auto udp = std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(t)) {
      loss->interfaceWhiteList = udp->interfaceWhiteList;
      loss->sendBufferSize = udp->sendBufferSize;
      loss->receiveBufferSize = udp->receiveBufferSize;
      peers_range = udp->maxInitialPeersRange;
    }
  }
  if (loss->interfaceWhiteList.empty()) loss->interfaceWhiteList.push_back("127.0.0.1");
  // Fast DDS 2.9.1's lossy transport builds its UDP base from a default descriptor, so an initial peer without a
  // port is tried for participant ids 0..3 only, whatever the descriptor says: two lossy participants that both
  // got a higher id never heard of each other (the controller and ik of fault_test's loss case, never matched
  // on PSM1/servo_cp, when they started after four others). So every such peer is given here as the metatraffic
  // ports of ids 0..range-1 of the participant's own profile.
  auto& builtin = qos.wire_protocol().builtin;
  const auto& port = qos.wire_protocol().port;
  eprosima::fastrtps::rtps::LocatorList_t peers;
  for (const auto& peer : builtin.initialPeersList) {
    if (peer.port != 0) {
      peers.push_back(peer);
      continue;
    }
    for (uint32_t id = 0; id < peers_range; ++id) {
      auto l = peer;
      l.port = port.getUnicastPort(static_cast<uint32_t>(options_.domain_id), id);
      peers.push_back(l);
    }
  }
  builtin.initialPeersList = peers;
  // A seeded pseudo-random draw per DATA submessage (the same sequence every run of this participant name). Not
  // an evenly spaced pattern: a deterministic drop-every-other-message starved periodic resends of a
  // participant pair at 50 %, so that their endpoints never matched.
  auto counters = loss_;
  const double percent = options_.inject_loss_percent;
  struct Draw {
    std::mutex mutex;
    std::mt19937 rng;
  };
  auto draw = std::make_shared<Draw>();
  draw->rng.seed(static_cast<std::mt19937::result_type>(std::hash<std::string>{}(options_.name)));
  loss->drop_data_messages_filter_ = [counters, percent, draw](eprosima::fastrtps::rtps::CDRMessage_t& msg) {
    // msg.pos is at the DATA submessage body: extraFlags, octetsToInlineQos, readerId, writerId. Builtin writers
    // (entity kind 0xC_: discovery, liveliness) always pass.
    if (msg.pos + 12 <= msg.length && (msg.buffer[msg.pos + 11] & 0xC0) == 0xC0) return false;
    std::lock_guard<std::mutex> lock(draw->mutex);
    if (std::uniform_real_distribution<double>(0.0, 100.0)(draw->rng) < percent) {
      counters->dropped++;
      return true;
    }
    counters->passed++;
    return false;
  };
  qos.transport().user_transports.clear();
  qos.transport().user_transports.push_back(loss);
}

bool Participant::Flush(std::chrono::milliseconds max_wait) {
  if (options_.in_process) return true;  // a write is delivered before it returns
  const int64_t ns = max_wait.count() * 1000000;
  const eprosima::fastrtps::Duration_t d(static_cast<int32_t>(ns / 1000000000),
                                         static_cast<uint32_t>(ns % 1000000000));
  return publisher_->wait_for_acknowledgments(d) == ReturnCode_t::RETCODE_OK;
}

Participant::~Participant() {
  if (participant_ == nullptr) return;
  if (options_.inject_loss_percent > 0.0) {
    const uint64_t d = loss_->dropped.load(), p = loss_->passed.load();
    std::fprintf(stderr, "%s: loss injection: dropped %llu of %llu outgoing user DATA messages (%.1f %%)\n",
                 options_.name.c_str(), static_cast<unsigned long long>(d), static_cast<unsigned long long>(d + p),
                 d + p > 0 ? 100.0 * static_cast<double>(d) / static_cast<double>(d + p) : 0.0);
  }
  participant_->delete_contained_entities();
  fdds::DomainParticipantFactory::get_instance()->delete_participant(participant_);
}

std::atomic<uint64_t>& Participant::DeserializeFailures(const std::string& type_name) {
  std::lock_guard<std::mutex> lock(failures_mutex_);
  auto& slot = failures_[type_name];
  if (!slot) slot = std::make_unique<std::atomic<uint64_t>>(0);
  return *slot;
}

void Participant::RegisterEndpoint(const std::string& topic, bool write, const std::atomic<int>* matched) {
  const DeclaredTopics& d = options_.declared;
  if (d.checked && !(d.read_any && !write)) {
    const auto& list = write ? d.writes : d.reads;
    if (std::find(list.begin(), list.end(), topic) == list.end()) {
      throw DdsError(options_.name + " creates a " + (write ? "writer" : "reader") + " on '" + topic +
                     "', which its declared ports do not list");
    }
  }
  std::lock_guard<std::mutex> lock(endpoints_mutex_);
  endpoints_.push_back({topic, write, matched});
}

void Participant::UnregisterEndpoint(const std::atomic<int>* matched) {
  std::lock_guard<std::mutex> lock(endpoints_mutex_);
  endpoints_.erase(std::remove_if(endpoints_.begin(), endpoints_.end(),
                                  [matched](const EndpointRecord& e) { return e.matched == matched; }),
                   endpoints_.end());
}

int Participant::MatchedOn(const std::string& topic, bool write) const {
  std::lock_guard<std::mutex> lock(endpoints_mutex_);
  int best = -1;
  for (const EndpointRecord& e : endpoints_) {
    if (e.topic == topic && e.write == write) best = std::max(best, e.matched->load());
  }
  return best;
}

bool Participant::DurableWriterProfile(const std::string& profile) const {
  eprosima::fastrtps::PublisherAttributes atts;
  if (eprosima::fastrtps::xmlparser::XMLProfileManager::fillPublisherAttributes(profile, atts, false) !=
      eprosima::fastrtps::xmlparser::XMLP_ret::XML_OK) {
    throw DdsError("QoS profile '" + profile + "' not found in '" + options_.profiles_file + "'");
  }
  return atts.qos.m_durability.kind != fdds::VOLATILE_DURABILITY_QOS;
}

fdds::Topic* Participant::GetTopic(const std::string& name, fdds::TypeSupport type) {
  if (options_.in_process) throw DdsError("topic '" + name + "': an in-process participant has no DDS topics");
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = topics_.find(name);
  if (it != topics_.end()) {
    if (it->second->get_type_name() != type.get_type_name()) {
      throw DdsError("topic '" + name + "' already exists with type " + it->second->get_type_name() + ", not " +
                     type.get_type_name());
    }
    return it->second;
  }
  if (participant_->find_type(type.get_type_name()).empty() &&
      type.register_type(participant_) != ReturnCode_t::RETCODE_OK) {
    throw DdsError("cannot register type " + type.get_type_name());
  }
  fdds::Topic* topic = participant_->create_topic(name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
  if (topic == nullptr) throw DdsError("cannot create topic '" + name + "'");
  topics_[name] = topic;
  return topic;
}

}  // namespace hfv::dds
