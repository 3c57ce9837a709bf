// Which critical services are alive, from their hfv/heartbeat samples (docs/FAULTS.md, docs/METHOD.md §Safety):
// hfv-supervisor holds the task while one is missing. Pure: the caller gives the receive times (steady clock, wall
// time: a heartbeat is wall-timed in both clock modes, HeartbeatPublisher::kKeepAlivePeriod).
//
// A service is missing when its newest heartbeat is older than the timeout, when it has never been heard from
// for the timeout since the monitor started, or when it says FAULT or STOPPING. A restarted service (a new pid)
// counts as alive from its first heartbeat on.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace hfv::service {

/// A HoldReason (idl/hfv.idl HOLD_*) for logs: "stale input", "service missing", ...; "?" if unknown.
const char* HoldReasonName(uint32_t reason);

class HeartbeatMonitor {
 public:
  using Clock = std::chrono::steady_clock;

  /// `services`: the names of the critical services (Heartbeat.service); `timeout` > 0.
  HeartbeatMonitor(std::vector<std::string> services, Clock::duration timeout, Clock::time_point start);

  /// A heartbeat of `service` (pid, ServiceState) received at `at`. Services not in the list are ignored.
  void Seen(const std::string& service, int32_t pid, uint32_t state, Clock::time_point at);

  /// The first missing critical service at `now` (in the order given), or "" if every one is alive. `why`, if
  /// given, says how it is missing ("no heartbeat for 1.3 s", "never heard from", "state FAULT").
  std::string Missing(Clock::time_point now, std::string* why = nullptr) const;

  /// Heartbeats counted per service and the number of pid changes seen (restarts), for logs and tests.
  uint64_t Count(const std::string& service) const;
  uint32_t Restarts(const std::string& service) const;

 private:
  struct Entry {
    std::string name;
    bool seen = false;
    int32_t pid = 0;
    uint32_t state = 0;
    Clock::time_point last{};
    uint64_t count = 0;
    uint32_t restarts = 0;
  };
  int IndexOf(const std::string& service) const;  // -1 if not critical

  std::vector<Entry> entries_;
  Clock::duration timeout_;
  Clock::time_point start_;
};

}  // namespace hfv::service
