// One writer per command-path input (docs/FAULTS.md, "Command integrity"): hfv-ik takes its target pose only from
// the first hfv-controller it hears, hfv-controller and hfv-ik their directive only from the first hfv-supervisor.
// Each watched reader latches its first writer (dds::Reader::AcceptOneWriter) and drops and counts any other
// writer's samples. Once one has been dropped, the service holds (HOLD_FOREIGN_WRITER) and its log names the
// topic and the writer, until an operator's OPERATOR_CLEAR_COMMANDER newer than the hold (hfv-monitor pub
// clear-commander, the request that also clears hfv-sim's commander hold): the readers then forget their latched
// writers, and the next sample's writer is latched.
//
// Not real-time safe to construct (allocates); Holding() allocates nothing unless it logs.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "service/log.hpp"

namespace hfv::service {

class OneWriterGuard {
 public:
  /// `service`: the name for the log ("hfv-ik"). Reads hfv/operator (state QoS) for the operator's clear.
  OneWriterGuard(dds::Participant& participant, std::string service)
      : service_(std::move(service)),
        operator_reader_(participant, dds::topics::kOperator, participant.Profile(dds::QosClass::kState), 16) {}

  /// Latches `reader`'s first writer from now on; `topic` names it in the log. `reader` must outlive this.
  template <class PST>
  void Watch(dds::Reader<PST>& reader, const char* topic) {
    reader.AcceptOneWriter();
    inputs_.push_back(Input{topic, [&reader] { return reader.ForeignSamples(); },
                            [&reader] { return reader.ForeignWriter(); }, [&reader] { reader.ReleaseWriter(); }});
  }

  /// Once per tick: whether the service holds for a refused writer (see the top).
  bool Holding(uint64_t tick) {
    for (Input& in : inputs_) {
      const uint64_t n = in.foreign();
      if (n <= in.seen) continue;
      in.seen = n;
      if (!holding_) {
        holding_ = true;
        operator_id_at_hold_ = operator_last_id_;
        const std::array<uint8_t, 16> guid = in.writer();
        Logf(LogLevel::kError,
             "%s: tick %llu: refused %s from a second writer (%s): holding until the operator clears it "
             "(hfv-monitor pub clear-commander)\n",
             service_.c_str(), static_cast<unsigned long long>(tick), in.topic, dds::WriterName(guid).c_str());
      }
    }
    msg::OperatorCommand c;
    while (operator_reader_.Pop(c)) {
      operator_last_id_ = std::max(operator_last_id_, c.request_id());
      if (c.action() != msg::OPERATOR_CLEAR_COMMANDER || !holding_ || c.request_id() <= operator_id_at_hold_) continue;
      holding_ = false;
      for (Input& in : inputs_) {
        in.release();
        in.seen = in.foreign();
      }
      Logf(LogLevel::kWarn, "%s: tick %llu: clear-commander request %llu: the next writer of each input is latched\n",
           service_.c_str(), static_cast<unsigned long long>(tick), static_cast<unsigned long long>(c.request_id()));
    }
    return holding_;
  }

  /// Samples refused over all watched inputs.
  uint64_t Refused() const {
    uint64_t n = 0;
    for (const Input& in : inputs_) n += in.foreign();
    return n;
  }

 private:
  struct Input {
    const char* topic;
    std::function<uint64_t()> foreign;
    std::function<std::array<uint8_t, 16>()> writer;
    std::function<void()> release;
    uint64_t seen = 0;
  };
  std::string service_;
  dds::Reader<msg::OperatorCommandPubSubType> operator_reader_;
  std::vector<Input> inputs_;
  bool holding_ = false;
  uint64_t operator_last_id_ = 0, operator_id_at_hold_ = 0;
};

}  // namespace hfv::service
