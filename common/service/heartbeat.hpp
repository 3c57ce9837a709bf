// The heartbeat every service publishes on hfv/heartbeat (status QoS class), about once a second or per tick.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>
#include <unistd.h>

#include <cstdint>
#include <string>

#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/topics.hpp"

namespace hfv::service {

class HeartbeatPublisher {
 public:
  HeartbeatPublisher(hfv::dds::Participant& participant, const std::string& service)
      : writer_(participant, hfv::dds::topics::kHeartbeat, participant.Profile(hfv::dds::QosClass::kStatus)) {
    hfv::dds::SetFixedString(msg_.service(), service);
    msg_.pid(static_cast<int32_t>(getpid()));
  }

  /// Publishes the current state; counters are totals since start. Real-time safe.
  void Publish(uint64_t tick, int64_t stamp_ns, uint32_t state, uint32_t hold_reason, uint64_t ticks,
               uint64_t bad_samples, uint64_t deadline_misses, uint64_t rejected_commands) {
    hfv::dds::Stamp(msg_, tick, stamp_ns);
    msg_.state(state);
    msg_.hold_reason(hold_reason);
    msg_.ticks(ticks);
    msg_.bad_samples(bad_samples);
    msg_.deadline_misses(deadline_misses);
    msg_.rejected_commands(rejected_commands);
    writer_.Write(msg_);
  }

 private:
  hfv::dds::Writer<hfv::msg::HeartbeatPubSubType> writer_;
  hfv::msg::Heartbeat msg_;
};

}  // namespace hfv::service
