// A service's ports: the topics (of the table in dds/topics.hpp) it reads and writes, declared once, in its
// ServiceInfo. From them come
//   - its --help text (PortsHelp) and its `--ports` listing (PortsListing), which deploy/pki turns into the
//     identity's DDS Security permissions;
//   - the endpoints it may create: its participant (ParticipantOptionsFor) refuses a reader or writer on an
//     undeclared topic (dds::DdsError at start);
//   - its lockstep ready checks (ReadyChecks, service/ready.hpp): every port marked `ready` must have matched a peer before tick 0.
// Not real-time safe (strings); everything here runs at start.
#pragma once

#include <string>
#include <vector>

#include "dds/participant.hpp"
#include "dds/topics.hpp"

namespace hfv::service {

struct Port {
  dds::TopicInfo topic;
  bool write = false;
  /// Lockstep: this endpoint must have matched a peer (a writer of what it reads, a reader of what it writes)
  /// before the service reports ACTIVE (the sim's start gate). Ports that only sometimes have a peer (the
  /// operator's requests, a status nobody need read) are not.
  bool ready = false;
  std::string note;  ///< for --help: what the service takes from it or puts in it ("" for none)
};

struct Ports {
  std::vector<Port> ports;
  bool read_any = false;  ///< reads every topic (recorders, monitors, bridges)
  /// False (the default, `Ports{}`): nothing declared, the participant is not checked (tools without a table).
  bool declared = false;
};

/// A port that the lockstep ready checks wait for, or one they do not (the ...Optional forms).
template <class PST>
Port Reads(const dds::Topic<PST>& topic, std::string note = "") {
  return {topic.info(), false, true, std::move(note)};
}
template <class PST>
Port ReadsOptional(const dds::Topic<PST>& topic, std::string note = "") {
  return {topic.info(), false, false, std::move(note)};
}
template <class PST>
Port Writes(const dds::Topic<PST>& topic, std::string note = "") {
  return {topic.info(), true, true, std::move(note)};
}
template <class PST>
Port WritesOptional(const dds::Topic<PST>& topic, std::string note = "") {
  return {topic.info(), true, false, std::move(note)};
}

/// Declared ports; hfv/heartbeat (written by every service, service/heartbeat.hpp) is added unless listed.
Ports DeclarePorts(std::vector<Port> ports, bool read_any = false);

/// "Reads:  hfv/features (Features, sensor): note\n        ...\nWrites: ...\n" ("" when nothing is declared).
std::string PortsHelp(const Ports& ports);
/// One line per port, for scripts: "read|write TOPIC TYPE QOS_CLASS" (and "read * - -" for read_any).
std::string PortsListing(const Ports& ports);
/// What the participant may create endpoints on (dds::ParticipantOptions::declared).
dds::DeclaredTopics DeclaredTopicsOf(const Ports& ports);

}  // namespace hfv::service
