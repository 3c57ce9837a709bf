// Combining inputs of one tick (docs/METHOD.md §Tick: a consumer combines the inputs of one tick, never whatever
// arrived last). A TickInput wraps a dds::Reader and hands out the sample of a given tick: older samples are
// dropped (counted), a sample of a later tick is kept for later and reported as kAhead, so that a service
// that waits for several inputs of tick n abandons n as soon as any input has moved past it (the system
// has moved on, e.g. after a lockstep timeout) instead of pairing samples of different ticks.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>

#include "dds/endpoint.hpp"
#include "service/service.hpp"

namespace hfv::service {

enum class TickWait {
  kReady,    ///< the sample of the tick is in `out`
  kAhead,    ///< the next sample belongs to a later tick (kept; see Pending())
  kTimeout,  ///< nothing for that tick within the timeout
  kStopped,  ///< SIGINT / SIGTERM
};

template <class PST>
class TickInput {
 public:
  using Msg = typename PST::type;
  explicit TickInput(dds::Reader<PST>& reader) : reader_(reader) {}

  /// Waits up to `timeout` (in slices, so that a stop request is seen within 50 ms) for the sample of `tick`.
  TickWait WaitFor(uint64_t tick, std::chrono::milliseconds timeout, Msg& out) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (pending_) {
        const uint64_t t = pending_->header().tick();
        if (t == tick) {
          out = *pending_;
          pending_.reset();
          return TickWait::kReady;
        }
        if (t > tick) return TickWait::kAhead;
        pending_.reset();
        dropped_++;
      }
      if (StopRequested()) return TickWait::kStopped;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
      if (left.count() <= 0) return TickWait::kTimeout;
      Msg m;
      if (reader_.PopWait(m, std::min(left, std::chrono::milliseconds(50)))) pending_ = m;
    }
  }

  /// The next queued sample's tick without consuming it (waits up to `timeout`); false if none.
  bool PeekTick(std::chrono::milliseconds timeout, uint64_t* tick) {
    if (!pending_) {
      Msg m;
      if (!reader_.PopWait(m, timeout)) return false;
      pending_ = m;
    }
    *tick = pending_->header().tick();
    return true;
  }

  /// Drops everything queued before the newest sample and returns that one's tick (lockstep catch-up).
  bool SkipToNewest(uint64_t* tick) {
    Msg m;
    while (reader_.Pop(m)) {
      if (pending_) dropped_++;
      pending_ = m;
    }
    if (!pending_) return false;
    *tick = pending_->header().tick();
    return true;
  }

  uint64_t Dropped() const { return dropped_; }
  dds::Reader<PST>& reader() { return reader_; }

 private:
  dds::Reader<PST>& reader_;
  std::optional<Msg> pending_;
  uint64_t dropped_ = 0;
};

}  // namespace hfv::service
