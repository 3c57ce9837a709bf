#include "service/ports.hpp"

#include <sstream>
#include <stdexcept>

#include "service/ready.hpp"

namespace hfv::service {

Ports DeclarePorts(std::vector<Port> ports, bool read_any) {
  bool heartbeat = false;
  for (const Port& p : ports) heartbeat = heartbeat || (p.write && dds::topics::kHeartbeat == p.topic.name);
  if (!heartbeat) ports.push_back(WritesOptional(dds::topics::kHeartbeat));
  return Ports{std::move(ports), read_any, true};
}

namespace {

// "hfv::msg::Features" -> "Features"
std::string ShortType(const char* type) {
  const std::string t(type);
  const size_t colon = t.rfind("::");
  return colon == std::string::npos ? t : t.substr(colon + 2);
}

void HelpLines(const Ports& ports, bool write, std::ostringstream& s) {
  bool first = true;
  if (!write && ports.read_any) {
    s << "Reads:  every hfv topic, each in its QoS class\n";
    first = false;
  }
  for (const Port& p : ports.ports) {
    if (p.write != write) continue;
    s << (first ? (write ? "Writes: " : "Reads:  ") : "        ") << p.topic.name << " (" << ShortType(p.topic.type)
      << ", " << dds::QosClassName(p.topic.qos) << ")";
    if (!p.note.empty()) s << ": " << p.note;
    s << "\n";
    first = false;
  }
}

}  // namespace

std::string PortsHelp(const Ports& ports) {
  if (!ports.declared) return "";
  std::ostringstream s;
  HelpLines(ports, false, s);
  HelpLines(ports, true, s);
  return s.str();
}

std::string PortsListing(const Ports& ports) {
  std::ostringstream s;
  if (ports.read_any) s << "read * - -\n";
  for (const Port& p : ports.ports) {
    s << (p.write ? "write " : "read ") << p.topic.name << " " << p.topic.type << " "
      << dds::QosClassName(p.topic.qos) << "\n";
  }
  return s.str();
}

dds::DeclaredTopics DeclaredTopicsOf(const Ports& ports) {
  dds::DeclaredTopics d;
  d.checked = ports.declared;
  d.read_any = ports.read_any;
  for (const Port& p : ports.ports) (p.write ? d.writes : d.reads).push_back(p.topic.name);
  return d;
}

std::vector<ReadyCheck> ReadyChecks(const Ports& ports, const dds::Participant& participant) {
  std::vector<ReadyCheck> checks;
  for (const bool write : {false, true}) {
    for (const Port& p : ports.ports) {
      if (p.write != write || !p.ready) continue;
      const std::string topic = p.topic.name;
      if (participant.MatchedOn(topic, write) < 0) {
        throw std::logic_error(participant.options().name + " declares a " + (write ? "writer" : "reader") +
                               " on " + topic + " but has none");
      }
      checks.push_back({"a " + topic + (write ? " reader" : " writer"),
                        [&participant, topic, write] { return participant.MatchedOn(topic, write) >= 1; }});
    }
  }
  return checks;
}

}  // namespace hfv::service
