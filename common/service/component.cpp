#include "service/component.hpp"

#include <chrono>

#include "service/log.hpp"
#include "service/service.hpp"

namespace hfv::service {

using namespace std::chrono_literals;

namespace {

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

void RunLockstep(Component& component, const std::vector<InputPort*>& inputs, const DriverOptions& o,
                 DriverStats* stats) {
  InputPort& first = *inputs.front();
  while (!StopRequested()) {
    uint64_t n = 0;
    if (!first.PeekTick(100ms, &n)) {
      component.Idle();
      continue;
    }
    if (first.Take(n, 0ms) != TickWait::kReady) continue;
    bool ready = true;
    for (size_t i = 1; i < inputs.size() && ready; ++i) {
      const TickWait w = inputs[i]->Take(n, o.tick_timeout);
      ready = w == TickWait::kReady;
      if (w == TickWait::kAhead || w == TickWait::kTimeout) stats->abandoned++;
      if (w == TickWait::kTimeout) {
        Logf(LogLevel::kWarn, "%s: tick %llu abandoned: no %s of that tick within the wall timeout\n", o.name.c_str(),
             static_cast<unsigned long long>(n), inputs[i]->topic().c_str());
      }
    }
    if (!ready) continue;
    component.Step(StepTick{n, first.SampleStampNs(), true});
  }
}

void RunRealtime(Component& component, const std::vector<InputPort*>& inputs, const DriverOptions& o) {
  InputPort& first = *inputs.front();
  while (!StopRequested()) {
    if (!first.TakeNext(100ms, o.stale_ns)) {
      component.Idle();
      continue;
    }
    const auto now = std::chrono::steady_clock::now();
    for (size_t i = 1; i < inputs.size(); ++i) inputs[i]->TakeLatest(now, o.stale_ns);
    component.Step(StepTick{first.SampleTick(), SteadyNowNs(), false});
  }
}

DriverOptions TickDriverOptions(const std::string& name, HeartbeatPublisher& heartbeat, const Startup& startup,
                                double tick_s, const dds::Participant& participant) {
  DriverOptions o;
  o.name = name;
  o.heartbeat = &heartbeat;
  // The ready checks are lockstep's (a realtime service reads some of its declared topics in one mode only).
  if (startup.clock_mode == "lockstep") o.ready_checks = ReadyChecks(startup.ports, participant);
  o.tick_timeout =
      std::chrono::milliseconds(static_cast<int64_t>(1000.0 * startup.config.sim().lockstep_wall_timeout_s()));
  o.stale_ns = static_cast<int64_t>(3.0 * tick_s * 1e9);
  return o;
}

int RunComponent(Component& component, bool lockstep, const DriverOptions& options) {
  const std::vector<InputPort*> inputs = component.Inputs();
  if (inputs.empty() || options.heartbeat == nullptr) {
    Logf(LogLevel::kError, "%s: a component needs an input and a heartbeat\n", options.name.c_str());
    return 1;
  }
  if (lockstep) {
    std::vector<ReadyCheck> checks = options.ready_checks;
    if (checks.empty()) {
      for (InputPort* in : inputs) checks.push_back({"a " + in->topic() + " writer", [in] { return in->Matched(); }});
    }
    if (!AwaitEndpoints(options.name, *options.heartbeat, checks, options.ready_timeout)) {
      return StopRequested() ? 0 : 1;
    }
  }
  DriverStats stats;
  if (lockstep) {
    RunLockstep(component, inputs, options, &stats);
  } else {
    RunRealtime(component, inputs, options);
  }
  component.Deactivate(stats);
  return 0;
}

}  // namespace hfv::service
