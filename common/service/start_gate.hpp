// The lockstep start gate (docs/METHOD.md §Tick): before tick 0 the owner of the clock waits until every service
// it awaits has been heard on hfv/heartbeat in a state other than SERVICE_STARTING, and until its own endpoints
// that those services need have matched, so that nobody misses tick 0. A service is known only by the name in its
// heartbeat; an awaited name heard from a second writer (a restart, or two processes under one name) is reported
// once, and either writer's state opens the gate.
//
// StartGate is the pure decision; AwaitStartGate runs it on a heartbeat reader. Neither is real-time code
// (both allocate); they run once, before the loop.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <cstdint>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "service/heartbeat.hpp"

namespace hfv::service {

/// The names of `awaited` (in their order) that are not in `states` (name -> the last ServiceState heard) or whose
/// last state is SERVICE_STARTING, as "a, b"; empty when every one is there.
std::string MissingServices(const std::vector<std::string>& awaited, const std::map<std::string, uint32_t>& states);

class StartGate {
 public:
  explicit StartGate(std::vector<std::string> awaited);

  /// Whether `name` is one of the awaited services.
  bool Awaits(const std::string& name) const;
  /// One heartbeat: the service's name, its ServiceState and its writer (dds::ReceiveInfo::writer). Returns true
  /// exactly once per awaited name, when it is first heard from a writer other than the first it came from.
  bool Hear(const std::string& name, uint32_t state, uint64_t writer);
  /// MissingServices of the awaited names and the states heard so far.
  std::string Missing() const { return MissingServices(awaited_, state_); }

 private:
  std::vector<std::string> awaited_;
  std::map<std::string, uint32_t> state_;      // the last state heard, by name
  std::map<std::string, uint64_t> writer_of_;  // the heartbeat writer each name was first heard from
  std::set<std::string> shared_;               // awaited names heard from more than one writer (reported)
};

struct StartGateWait {
  std::string process;      ///< the log lines' prefix, e.g. "hfv-sim"
  double timeout_s = 120.0; ///< give up after this much wall time
  /// The owner's own endpoints still unmatched, appended as they are to the missing list (e.g. " (ik's joint
  /// command writer)"); empty when all have matched. May be empty (no such endpoints).
  std::function<std::string()> endpoints_missing;
  std::int64_t stamp_ns = 0;  ///< the stamp of the STARTING heartbeats published while waiting
};

/// Every 50 ms: takes every heartbeat from `heartbeats` into `gate`, returns true when nothing is missing (gate
/// and endpoints), false when a stop is requested or the timeout has passed (logged with what was missing);
/// otherwise publishes a SERVICE_STARTING heartbeat (HOLD_STARTUP, tick 0) and waits. Logs what it waits for
/// every 5 s.
bool AwaitStartGate(StartGate& gate, hfv::dds::Reader<hfv::msg::HeartbeatPubSubType>& heartbeats,
                    HeartbeatPublisher& heartbeat, const StartGateWait& wait);

}  // namespace hfv::service
