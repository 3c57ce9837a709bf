// Fast DDS participant of an hfv process, made only from the loopback-only profile (docs/METHOD.md §Network).
//
// The profiles file (configs/dds/hfv_profiles.xml by default) is loaded explicitly before the participant is
// created; if it cannot be loaded, or the named participant profile is missing, construction throws rather
// than fall back to Fast DDS's built-in defaults (which bind every interface).
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "dds/decode.hpp"
#include "dds/topics.hpp"

namespace hfv::dds {

class DdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace detail {
/// The generated PubSubType with a deserialiser that never throws: a malformed payload (e.g. a boolean byte
/// other than 0/1, which fastddsgen 2.3 code lets escape as BadParamException) is counted and reported as a
/// failed deserialisation, so Fast DDS drops that change instead of keeping it at the head of the history.
template <class PST>
class GuardedType : public PST {
 public:
  explicit GuardedType(std::atomic<uint64_t>* failures) : failures_(failures) {}
  /// What take_next_sample() runs on each received payload (and the wire fuzz target on its input).
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override {
    const bool ok = Deserialize<PST>(*this, *payload, *static_cast<typename PST::type*>(data));
    if (!ok) (*failures_)++;
    return ok;
  }

 private:
  std::atomic<uint64_t>* failures_;
};
}  // namespace detail

/// The topics a participant may create endpoints on (a service's declared ports, service/ports.hpp). Unchecked
/// (the default: tests, tools) allows every topic.
struct DeclaredTopics {
  bool checked = false;
  bool read_any = false;  ///< every topic may be read (recorders, monitors)
  std::vector<std::string> reads;
  std::vector<std::string> writes;
};

/// Participant properties every hfv participant sends with discovery: its host name and process id.
inline constexpr const char* kHostProperty = "hfv.host";
inline constexpr const char* kPidProperty = "hfv.pid";
/// The value of the property `name` (kHostProperty, kPidProperty) that a discovered participant sent; "" if none.
std::string AnnouncedProperty(const eprosima::fastrtps::rtps::ParticipantProxyData& data, const char* name);

/// The process id another participant announced (kPidProperty) when a participant of this process discovered it:
/// the one made without a listener of its own (every service's) keeps what it discovers, by GUID prefix, until
/// that participant leaves. `guid` is any GUID of the peer (a writer's, ReceiveInfo::writer_guid); -1 when it was
/// not discovered or announced nothing. Unlike the GUID's layout (GuidPid), this holds with DDS Security too, whose
/// GUIDs say nothing of the process.
long AnnouncedPid(const std::array<uint8_t, 16>& guid);

struct ParticipantOptions {
  int domain_id = 0;
  /// Fast DDS XML profiles file; empty: DefaultProfilesFile().
  std::string profiles_file;
  std::string participant_profile = "hfv_participant";
  /// Participant name seen in discovery (e.g. "hfv-sim").
  std::string name = "hfv";
  /// Rig id ([A-Za-z0-9_]+, or empty): every endpoint of the participant is in DDS partition RigPartition(rig),
  /// so that several rigs share a domain without crosstalk. Empty: the default partition (no rig).
  std::string rig;
  /// Multi-host deployments (docs/DEPLOYMENT.md). Empty: loopback only, the profile as it is (docs/METHOD.md
  /// §Network). Set: this host's IPv4 address; the profile's UDP transport is whitelisted to it instead of 127.0.0.1,
  /// and metatraffic is announced on it. Discovery then goes to `discovery_server` if set, else to `peers`.
  std::string host_address;
  /// With host_address: unicast initial peers, IPv4 addresses of the other hosts (and this one).
  std::vector<std::string> peers;
  /// With host_address: "IP:PORT" of a Fast DDS Discovery Server (`fast-discovery-server -i 0`); the participant
  /// is its CLIENT (no initial peers, no multicast).
  std::string discovery_server;
  /// "lockstep" or "realtime": selects the QoS profile set.
  std::string clock_mode = "lockstep";
  /// Optional participant listener, attached at creation so that no discovery event is missed.
  eprosima::fastdds::dds::DomainParticipantListener* listener = nullptr;
  /// DDS Security (docs/DEPLOYMENT.md §Security): the folder made by deploy/pki. Empty: security off, the
  /// participant is unauthenticated and sees only other unauthenticated ones.
  std::string security_dir;
  /// With security_dir: whose certificate, key and permissions the participant uses (files
  /// `<identity>.cert.pem`, `<identity>.key.pem`, `<identity>.permissions.smime` of security_dir).
  std::string identity;
  /// Fault tests (> 0): the profile's transport is replaced by Fast DDS's test_UDPv4TransportDescriptor on
  /// 127.0.0.1 (same buffers, builtin transports still off) that drops this share [%] of the outgoing user DATA
  /// submessages' datagrams, evenly spread; discovery traffic, heartbeats and acknacks pass.
  double inject_loss_percent = 0.0;
  /// Where the participant may read and write: an endpoint on another topic is refused (DdsError) as it is
  /// created, so a service's declared ports are the endpoints it has.
  DeclaredTopics declared;
  /// No DDS: the participant's endpoints meet the other in-process participants' on the process's bus
  /// (local_bus.hpp; hfv-inproc). Domain, rig, hosts, security and loss injection then play no part; the
  /// profiles file is still read, for the QoS classes' durability.
  bool in_process = false;
};

/// Outgoing user DATA submessages of a participant with loss injection: how many were dropped / sent on.
struct InjectedLoss {
  std::atomic<uint64_t> dropped{0};
  std::atomic<uint64_t> passed{0};
};

/// The DDS partition of a rig: "hfv.rig.<rig>"; "" (the default partition) for no rig.
std::string RigPartition(const std::string& rig);

/// True if `rig` is a valid rig id: empty, or letters, digits and '_' only.
bool IsValidRigId(const std::string& rig);

/// True if `s` is a dotted IPv4 address (four numbers 0..255).
bool IsIpv4Address(const std::string& s);

/// Splits "IP:PORT" (an IPv4 address, a port 1..65535, nothing else) into *ip and *port; false if `s` is not one.
bool ParseIpv4Endpoint(const std::string& s, std::string* ip, uint32_t* port);

/// The files of one identity in a deploy/pki folder.
struct SecurityFiles {
  std::string ca_cert, governance, cert, key, permissions;
};

/// The files of `identity` in `dir`, checked: each readable, the key readable by its owner only (mode 0600 or
/// stricter), governance and permissions S/MIME-signed documents. Throws DdsError naming the file and what to do.
SecurityFiles CheckSecurityFiles(const std::string& dir, const std::string& identity);

/// The `dds.sec.*` properties (PKI-DH authentication, Access-Permissions, AES-GCM-GMAC crypto) for those files.
void AddSecurityProperties(const SecurityFiles& files, eprosima::fastdds::dds::DomainParticipantQos& qos);

/// The DDS Security folder a process uses, from its --security value: "off" -> "" (security off); a folder -> that
/// folder; "" (not given) -> $HFV_SECURITY if set (a folder, or "off"), else DefaultSecurityDir(): security is on
/// unless a user turns it off.
std::string ResolveSecurityDir(const std::string& flag);

/// runs/live/pki of the source tree this was built from: the PKI of deploy/up's default run folder.
std::string DefaultSecurityDir();

/// $HFV_DDS_PROFILES if set, else configs/dds/hfv_profiles.xml of the source tree this was built from.
std::string DefaultProfilesFile();

/// Loads the profiles file into the participant factory (once per file per process). Throws DdsError.
void LoadProfiles(const std::string& file);

/// Owns a DomainParticipant, one Publisher and one Subscriber, and the topics created through it.
/// Not copyable. Destroying it deletes every entity it contains (writers and readers must be gone first).
class Participant {
 public:
  explicit Participant(const ParticipantOptions& options);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  eprosima::fastdds::dds::DomainParticipant* get() const { return participant_; }
  eprosima::fastdds::dds::Publisher* publisher() const { return publisher_; }
  eprosima::fastdds::dds::Subscriber* subscriber() const { return subscriber_; }
  const ParticipantOptions& options() const { return options_; }
  /// Made with ParticipantOptions::in_process: no DDS entity exists (get(), publisher() and subscriber() are null).
  bool in_process() const { return options_.in_process; }
  /// In process: this participant's number on the bus (local::MakeEndpointId).
  uint32_t local_number() const { return local_number_; }
  /// Whether writers of the named QoS profile keep samples for late readers (TRANSIENT_LOCAL or stronger).
  bool DurableWriterProfile(const std::string& profile) const;

  /// The topic `name` of the given type, created on first use (registers the type). Throws DdsError.
  eprosima::fastdds::dds::Topic* GetTopic(const std::string& name, eprosima::fastdds::dds::TypeSupport type);

  /// The topic `name` of type PST, registering PST wrapped in detail::GuardedType (every hfv endpoint uses this).
  template <class PST>
  eprosima::fastdds::dds::Topic* GetGuardedTopic(const std::string& name) {
    auto& failures = DeserializeFailures(PST().getName());
    return GetTopic(name, eprosima::fastdds::dds::TypeSupport(new detail::GuardedType<PST>(&failures)));
  }

  /// Every Reader and Writer of this participant registers itself here as it is created, and leaves as it is
  /// deleted. Throws DdsError when options().declared is checked and does not list `topic` for that direction.
  /// `matched`: the endpoint's count of matched peers (read from any thread).
  void RegisterEndpoint(const std::string& topic, bool write, const std::atomic<int>* matched);
  void UnregisterEndpoint(const std::atomic<int>* matched);
  /// The most peers any registered endpoint on `topic` in that direction has matched; -1 when there is none.
  int MatchedOn(const std::string& topic, bool write) const;

  /// Malformed payloads of the named type that this participant failed to deserialise.
  std::atomic<uint64_t>& DeserializeFailures(const std::string& type_name);

  /// Profile name for a QoS class in this participant's clock mode.
  std::string Profile(QosClass qos_class) const { return QosProfileName(options_.clock_mode, qos_class); }

  /// Waits up to `max_wait` until every reliable writer's samples are acknowledged by its matched readers (a
  /// process about to exit calls it so that its last samples arrive). False if it timed out.
  bool Flush(std::chrono::milliseconds max_wait);

  /// Loss injection counters (all zero without ParticipantOptions::inject_loss_percent).
  const InjectedLoss& injected_loss() const { return *loss_; }

 private:
  void InjectLoss(eprosima::fastdds::dds::DomainParticipantQos& qos);
  void PlaceOnHost(eprosima::fastdds::dds::DomainParticipantQos& qos) const;

  ParticipantOptions options_;
  // Without options.listener: keeps the peers' announced process ids (AnnouncedPid); destroyed after participant_.
  std::unique_ptr<eprosima::fastdds::dds::DomainParticipantListener> peer_listener_;
  uint32_t local_number_ = 0;
  std::shared_ptr<InjectedLoss> loss_ = std::make_shared<InjectedLoss>();
  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  std::mutex mutex_;
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
  struct EndpointRecord {
    std::string topic;
    bool write;
    const std::atomic<int>* matched;
  };
  mutable std::mutex endpoints_mutex_;
  std::vector<EndpointRecord> endpoints_;
  std::mutex failures_mutex_;
  std::map<std::string, std::unique_ptr<std::atomic<uint64_t>>> failures_;
};

}  // namespace hfv::dds
