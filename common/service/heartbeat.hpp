// The heartbeat every service publishes on hfv/heartbeat (status QoS class): on every Publish (per tick or on a
// state change, as the service chooses) and, from a keep-alive thread, again whenever nothing was published for
// kKeepAlivePeriod. So a service that is alive but waiting (a lockstep input that is late, a stalled peer) keeps
// beating, and a missing heartbeat means the process is dead, stopped, or cut off (hfv-supervisor's
// HeartbeatMonitor, issue 7).
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>
#include <unistd.h>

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

class HeartbeatPublisher {
 public:
  /// A missing heartbeat is judged against a few of these periods (task.heartbeat_timeout_s, default 1 s).
  static constexpr std::chrono::milliseconds kKeepAlivePeriod{250};

  HeartbeatPublisher(hfv::dds::Participant& participant, const std::string& service)
      : writer_(participant, hfv::dds::topics::kHeartbeat, participant.Profile(hfv::dds::QosClass::kStatus)) {
    hfv::dds::SetFixedString(msg_.service(), service);
    msg_.pid(static_cast<int32_t>(getpid()));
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

  /// Publishes the current state; counters are totals since start. Does not allocate.
  void Publish(uint64_t tick, int64_t stamp_ns, uint32_t state, uint32_t hold_reason, uint64_t ticks,
               uint64_t bad_samples, uint64_t deadline_misses, uint64_t rejected_commands) {
    std::lock_guard<std::mutex> lock(mutex_);
    hfv::dds::Stamp(msg_, tick, stamp_ns);
    msg_.state(state);
    msg_.hold_reason(hold_reason);
    msg_.ticks(ticks);
    msg_.bad_samples(bad_samples);
    msg_.deadline_misses(deadline_misses);
    msg_.rejected_commands(rejected_commands);
    writer_.Write(msg_);
    published_ = true;
    last_ = std::chrono::steady_clock::now();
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
