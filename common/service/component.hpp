// A per-tick service as a component, and the two drivers that run every component.
//
// A component is written in four parts:
//   configure   its constructor, from the parsed and validated config (service::Startup): parameters, the
//               participant and every endpoint; throws on a bad config (service::Main prints it, exit 1);
//   activate    Inputs(): the inputs the drivers fill for each step; the endpoints that must have matched a peer
//               before lockstep tick 0 (the ready checks) come from the service's declared ports
//               (service/ports.hpp, TickDriverOptions);
//   step        Step(): one tick's inputs (in the ports) to its outputs (written by the component);
//   deactivate  Deactivate(): after the loop, on SIGINT / SIGTERM (the last log line).
// RunComponent() runs it in the startup's clock mode:
//   lockstep  waits for the ready checks (DriverOptions::ready_timeout, else exit 1), then for each tick n of the
//             first input waits for the sample of tick n of every other input in turn, each up to
//             DriverOptions::tick_timeout; an input that times out or has moved past n abandons the tick
//             (counted, logged on a timeout, no step). docs/ARCHITECTURE.md §Clocks.
//   realtime  no handshake; each new sample of the first input is stepped with the newest sample of every other
//             input, each judged stale when it arrived longer than DriverOptions::stale_ns ago.
// Between samples (100 ms without one) the driver calls Idle(), where the component sends its keep-alive
// heartbeat. The component keeps its own counters and hold logic; the drivers keep none but abandoned ticks.
//
// Real-time safety: the drivers allocate nothing per tick (a port's sample is a member, copied into); Step and
// Idle run on the driver's (the main) thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "service/heartbeat.hpp"
#include "service/ready.hpp"
#include "service/service.hpp"
#include "service/tick_input.hpp"

namespace hfv::service {

/// One input of a component as the drivers see it. The sample itself is in the typed Input<PST>.
class InputPort {
 public:
  explicit InputPort(std::string topic) : topic_(std::move(topic)) {}
  virtual ~InputPort() = default;
  InputPort(const InputPort&) = delete;
  InputPort& operator=(const InputPort&) = delete;

  const std::string& topic() const { return topic_; }
  /// The step has a sample of this input (lockstep: always; realtime: the reader has had one).
  bool have() const { return have_; }
  /// The sample arrived within DriverOptions::stale_ns of the step (lockstep: always true).
  bool fresh() const { return fresh_; }

  /// The reader has matched a writer (its ready check).
  virtual bool Matched() const = 0;
  /// Lockstep: the tick of the next queued sample, without taking it (waits up to `timeout`).
  virtual bool PeekTick(std::chrono::milliseconds timeout, uint64_t* tick) = 0;
  /// Lockstep: takes the sample of `tick` (service::TickInput::WaitFor); sets have and fresh on kReady.
  virtual TickWait Take(uint64_t tick, std::chrono::milliseconds timeout) = 0;
  /// Realtime: takes the next queued sample (waits up to `timeout`); have and fresh by `stale_ns`.
  virtual bool TakeNext(std::chrono::milliseconds timeout, int64_t stale_ns) = 0;
  /// Realtime: the newest sample, judged at `now` by `stale_ns`; without one the sample is a default one.
  virtual void TakeLatest(std::chrono::steady_clock::time_point now, int64_t stale_ns) = 0;
  /// The sample's header tick and stamp [ns].
  virtual uint64_t SampleTick() const = 0;
  virtual int64_t SampleStampNs() const = 0;

 protected:
  void Mark(bool have, bool fresh) {
    have_ = have;
    fresh_ = fresh;
  }

 private:
  std::string topic_;
  bool have_ = false;
  bool fresh_ = false;
};

/// A typed input over a dds::Reader (which the component owns and may read directly, e.g. for its counters).
template <class PST>
class Input final : public InputPort {
 public:
  using Msg = typename PST::type;
  Input(dds::Reader<PST>& reader, std::string topic) : InputPort(std::move(topic)), reader_(reader), tick_(reader) {}

  /// The sample of the current step (valid while have()).
  const Msg& sample() const { return sample_; }
  dds::Reader<PST>& reader() { return reader_; }

  bool Matched() const override { return reader_.counters().matched >= 1; }
  bool PeekTick(std::chrono::milliseconds timeout, uint64_t* tick) override { return tick_.PeekTick(timeout, tick); }
  TickWait Take(uint64_t tick, std::chrono::milliseconds timeout) override {
    const TickWait w = tick_.WaitFor(tick, timeout, sample_);
    if (w == TickWait::kReady) Mark(true, true);
    return w;
  }
  bool TakeNext(std::chrono::milliseconds timeout, int64_t stale_ns) override {
    dds::ReceiveInfo info;
    if (!reader_.PopWait(sample_, timeout, &info)) return false;
    Mark(true, dds::ArrivalAgeNs(info) <= stale_ns);
    return true;
  }
  void TakeLatest(std::chrono::steady_clock::time_point now, int64_t stale_ns) override {
    dds::ReceiveInfo info;
    if (reader_.Latest(sample_, &info)) {
      Mark(true, dds::ArrivalAgeNs(info, now) <= stale_ns);
    } else {
      sample_ = Msg();
      Mark(false, false);
    }
  }
  uint64_t SampleTick() const override { return sample_.header().tick(); }
  int64_t SampleStampNs() const override { return static_cast<int64_t>(sample_.header().stamp_ns()); }

 private:
  dds::Reader<PST>& reader_;
  TickInput<PST> tick_;
  Msg sample_;
};

/// One step as the driver serves it.
struct StepTick {
  uint64_t tick = 0;     ///< lockstep: the tick served; realtime: the first input's header tick
  int64_t stamp_ns = 0;  ///< lockstep: the first input's stamp (sim time); realtime: CLOCK_MONOTONIC at the step
  bool lockstep = true;
};

/// What the drivers counted, for Deactivate.
struct DriverStats {
  uint64_t abandoned = 0;  ///< lockstep ticks abandoned (an input timed out or had moved past the tick)
};

class Component {
 public:
  virtual ~Component() = default;
  /// Activate: the inputs, in the order the lockstep driver waits for them; the first drives the tick (lockstep:
  /// its next sample's tick is served; realtime: each new sample of it is a step). Called once; the pointers
  /// stay valid while the component lives.
  virtual std::vector<InputPort*> Inputs() = 0;
  /// Step: every input's sample is in its port (realtime: see have() and fresh()).
  virtual void Step(const StepTick& t) = 0;
  /// Called when no sample of the first input came for 100 ms (the keep-alive heartbeat).
  virtual void Idle() = 0;
  /// Deactivate: after the loop ended on a stop request.
  virtual void Deactivate(const DriverStats& stats) = 0;
};

struct DriverOptions {
  std::string name;  ///< "hfv-controller", for the log
  HeartbeatPublisher* heartbeat = nullptr;  ///< STARTING heartbeats while the ready checks wait (required)
  std::chrono::seconds ready_timeout{120};
  std::chrono::milliseconds tick_timeout{5000};  ///< lockstep: each input of a tick, sim.lockstep_wall_timeout_s
  int64_t stale_ns = 0;  ///< realtime: an input older than this by arrival is stale
  /// Lockstep: what must have matched before tick 0 (ReadyChecks of the declared ports); empty: every input's
  /// writer.
  std::vector<ReadyCheck> ready_checks;
};

/// The options of a service on the tick: `name`, `heartbeat`, each lockstep input waited for up to the config's
/// sim.lockstep_wall_timeout_s, realtime inputs stale after 3 ticks of `tick_s` [s], and the ready checks of
/// startup.ports on `participant` (throws std::logic_error for a declared port without an endpoint).
DriverOptions TickDriverOptions(const std::string& name, HeartbeatPublisher& heartbeat, const Startup& startup,
                                double tick_s, const dds::Participant& participant);

/// Runs `component` until a stop request: lockstep (`lockstep`) or realtime, as the header says. Returns the exit
/// code: 0 after a stop request, 1 when the lockstep ready checks time out.
int RunComponent(Component& component, bool lockstep, const DriverOptions& options);

/// The two drivers alone, after the ready checks, until a stop request (`inputs`: component.Inputs(), not empty).
/// RunComponent calls them; tests drive them with their own ports.
void RunLockstep(Component& component, const std::vector<InputPort*>& inputs, const DriverOptions& options,
                 DriverStats* stats);
void RunRealtime(Component& component, const std::vector<InputPort*>& inputs, const DriverOptions& options);

}  // namespace hfv::service
