// The heartbeat every service publishes on hfv/heartbeat (status QoS class): on a Publish (per tick or on a
// state change, as the service chooses) that changes its state, hold reason or a counter other than `ticks`, or
// that comes kMinPeriod after the last one sent; and, from a keep-alive thread, again whenever nothing was sent
// for kKeepAlivePeriod. A lockstep loop at 10x real time ticks every 3 ms: one heartbeat per tick from every
// service was a third of the samples on the wire, for a health check judged in seconds. So a service that is
// alive but waiting (a lockstep input that is late, a stalled peer) keeps beating, and a missing heartbeat means
// the process is dead, stopped, or cut off (hfv-supervisor's HeartbeatMonitor; docs/FAULTS.md).
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/topics.hpp"

namespace hfv::service {

/// The service name a heartbeat carries (its fixed-size field is NUL-padded).
inline std::string ServiceName(const hfv::msg::Heartbeat& hb) {
  return std::string(hb.service().data(), std::find(hb.service().begin(), hb.service().end(), '\0'));
}

/// The digest of the config this process runs (service::ConfigDigest of its resolved config; 0: none, e.g. a tool
/// without a config), set once by service::Main before the service starts, carried by every heartbeat the process
/// publishes: hfv-supervisor holds the task when a critical service runs another config than its own.
inline std::atomic<uint64_t>& ProcessConfigDigest() {
  static std::atomic<uint64_t> digest{0};
  return digest;
}

class HeartbeatPublisher {
 public:
  /// A missing heartbeat is judged against a few of these periods (task.heartbeat_timeout_s, default 1 s).
  static constexpr std::chrono::milliseconds kKeepAlivePeriod{250};
  /// Publishes that change nothing but the tick and the `ticks` count are sent at most this often.
  static constexpr std::chrono::milliseconds kMinPeriod{100};

  HeartbeatPublisher(hfv::dds::Participant& participant, const std::string& service)
      : writer_(participant, hfv::dds::topics::kHeartbeat) {
    hfv::dds::SetFixedString(msg_.service(), service);
    msg_.pid(static_cast<int32_t>(getpid()));
    msg_.config_digest(ProcessConfigDigest().load());
    keep_alive_ = std::thread([this] { KeepAlive(); });
  }

  ~HeartbeatPublisher() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    wake_.notify_all();
    keep_alive_.join();
  }

  HeartbeatPublisher(const HeartbeatPublisher&) = delete;
  HeartbeatPublisher& operator=(const HeartbeatPublisher&) = delete;

  /// Publishes the current state (see the top of this file for when it is sent); counters are totals since start.
  /// Does not allocate.
  void Publish(uint64_t tick, int64_t stamp_ns, uint32_t state, uint32_t hold_reason, uint64_t ticks,
               uint64_t bad_samples, uint64_t deadline_misses, uint64_t rejected_commands) {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto now = std::chrono::steady_clock::now();
    const bool changed = !published_ || state != msg_.state() || hold_reason != msg_.hold_reason() ||
                         bad_samples != msg_.bad_samples() || deadline_misses != msg_.deadline_misses() ||
                         rejected_commands != msg_.rejected_commands();
    hfv::dds::Stamp(msg_, tick, stamp_ns);
    msg_.state(state);
    msg_.hold_reason(hold_reason);
    msg_.ticks(ticks);
    msg_.bad_samples(bad_samples);
    msg_.deadline_misses(deadline_misses);
    msg_.rejected_commands(rejected_commands);
    if (!changed && now - last_ < kMinPeriod) return;
    writer_.Write(msg_);
    published_ = true;
    last_ = now;
  }

 private:
  // Re-sends the last heartbeat (a new sequence number, the same state and tick) after a quiet period.
  void KeepAlive() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!stopping_) {
      wake_.wait_for(lock, kKeepAlivePeriod);
      if (stopping_ || !published_) continue;
      if (std::chrono::steady_clock::now() - last_ < kKeepAlivePeriod) continue;
      writer_.Write(msg_);
      last_ = std::chrono::steady_clock::now();
    }
  }

  hfv::dds::Writer<hfv::msg::HeartbeatPubSubType> writer_;
  hfv::msg::Heartbeat msg_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool published_ = false;
  std::chrono::steady_clock::time_point last_{};
  std::thread keep_alive_;
};

}  // namespace hfv::service
