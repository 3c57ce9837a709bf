// The lockstep start-up handshake of a service (docs/METHOD.md §Tick): a VOLATILE reader misses what was written before
// it matched, so nobody may miss tick 0. A service reports SERVICE_STARTING in its heartbeat until each of its
// endpoints has matched a peer, then SERVICE_ACTIVE; the sim starts tick 0 only once the services it awaits
// (hfv-sim --await) are ACTIVE.
#pragma once

#include <hfv/msg/hfv.h>

#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "service/heartbeat.hpp"
#include "service/ports.hpp"
#include "service/service.hpp"

namespace hfv::service {

/// One endpoint to wait for: a name for the log and a check (e.g. reader.counters().matched >= 1).
using ReadyCheck = std::pair<std::string, std::function<bool()>>;

/// The lockstep ready checks of `ports` on `participant`: reads first, then writes, in their declared order,
/// "a TOPIC writer" / "a TOPIC reader". Throws std::logic_error when a ready port has no endpoint on the
/// participant (a declared port the service never created).
std::vector<ReadyCheck> ReadyChecks(const Ports& ports, const dds::Participant& participant);

/// Publishes STARTING heartbeats every 100 ms until every check passes (true), a stop is requested or
/// `timeout` passes (false, after printing what was still missing). Prints what it waits for every 5 s.
inline bool AwaitEndpoints(const std::string& service, HeartbeatPublisher& heartbeat,
                           const std::vector<ReadyCheck>& checks, std::chrono::seconds timeout) {
  const auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  for (;;) {
    std::string missing;
    for (const auto& [name, ok] : checks) {
      if (!ok()) missing += (missing.empty() ? "" : ", ") + name;
    }
    if (missing.empty()) return true;
    const auto now = std::chrono::steady_clock::now();
    if (now - start > timeout) {
      std::fprintf(stderr, "%s: gave up after %lld s waiting for: %s\n", service.c_str(),
                   static_cast<long long>(timeout.count()), missing.c_str());
      return false;
    }
    if (now - last_report > std::chrono::seconds(5)) {
      std::fprintf(stderr, "%s: waiting for %s\n", service.c_str(), missing.c_str());
      last_report = now;
    }
    heartbeat.Publish(0, 0, hfv::msg::SERVICE_STARTING, hfv::msg::HOLD_STARTUP, 0, 0, 0, 0);
    if (SleepUnlessStopped(std::chrono::milliseconds(100))) return false;
  }
}

}  // namespace hfv::service
