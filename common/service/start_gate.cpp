#include "service/start_gate.hpp"

#include <algorithm>
#include <chrono>
#include <utility>

#include "service/log.hpp"
#include "service/service.hpp"

namespace hfv::service {

std::string MissingServices(const std::vector<std::string>& awaited, const std::map<std::string, uint32_t>& states) {
  std::string missing;
  for (const std::string& name : awaited) {
    auto it = states.find(name);
    if (it == states.end() || it->second == hfv::msg::SERVICE_STARTING) missing += (missing.empty() ? "" : ", ") + name;
  }
  return missing;
}

StartGate::StartGate(std::vector<std::string> awaited) : awaited_(std::move(awaited)) {}

bool StartGate::Awaits(const std::string& name) const {
  return std::find(awaited_.begin(), awaited_.end(), name) != awaited_.end();
}

bool StartGate::Hear(const std::string& name, uint32_t state, uint64_t writer) {
  state_[name] = state;
  const uint64_t first = writer_of_.emplace(name, writer).first->second;
  return first != writer && Awaits(name) && shared_.insert(name).second;
}

bool AwaitStartGate(StartGate& gate, hfv::dds::Reader<hfv::msg::HeartbeatPubSubType>& heartbeats,
                    HeartbeatPublisher& heartbeat, const StartGateWait& wait) {
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + std::chrono::duration<double>(wait.timeout_s);
  auto last_report = Clock::now() - std::chrono::seconds(10);
  const char* process = wait.process.c_str();
  for (;;) {
    hfv::msg::Heartbeat hb;
    hfv::dds::ReceiveInfo info;
    while (heartbeats.Pop(hb, &info)) {
      const std::string name = ServiceName(hb);
      if (gate.Hear(name, hb.state(), info.writer)) {
        Logf(LogLevel::kWarn,
             "%s: lockstep start: the heartbeat '%s' comes from two participants (a restart, or two processes or "
             "observers under one name); the ACTIVE of either opens the gate\n",
             process, name.c_str());
      }
    }
    std::string missing = gate.Missing();
    if (wait.endpoints_missing) missing += wait.endpoints_missing();
    if (missing.empty()) return true;
    if (StopRequested()) return false;
    if (Clock::now() > deadline) {
      Logf(LogLevel::kError, "%s: lockstep start: gave up after %.0f s waiting for: %s\n", process, wait.timeout_s,
           missing.c_str());
      return false;
    }
    if (Clock::now() - last_report > std::chrono::seconds(5)) {
      Logf(LogLevel::kInfo, "%s: lockstep start: waiting for %s\n", process, missing.c_str());
      last_report = Clock::now();
    }
    heartbeat.Publish(0, wait.stamp_ns, hfv::msg::SERVICE_STARTING, hfv::msg::HOLD_STARTUP, 0, 0, 0, 0);
    SleepUnlessStopped(std::chrono::milliseconds(50));
  }
}

}  // namespace hfv::service
