// Every hfv topic as data, for the tools that handle topics generically (hfv-record, hfv-replay, hfv-foxglove,
// hfv-monitor): name, wire type, QoS class, and type-erased endpoints that move exact CDR payloads.
//
// - A Tap is a DDS reader of one topic whose listener takes each sample, serialises it again with the type's
//   PubSubType (the exact bytes Fast DDS puts on the wire, 4-byte encapsulation header included, since every
//   hfv type is fixed-size) and hands it to a handler on the listener thread. The handler must be short (it
//   holds the listener thread) and may be called from several threads at once (one per tap). A tap skips
//   samples written by its own participant (a tool's own heartbeat is not part of the run).
// - A RawWriter publishes such a payload back (deserialised into the type, then written unchanged: the
//   header, seq included, is the recorded one), with a widened history as well.
// Readers and writers come from the topic's named QoS profile of the participant's clock mode; a Tap widens
// the history (KEEP_LAST `depth`) so that a burst is not overwritten before the listener takes it.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dds/participant.hpp"
#include "dds/topics.hpp"

namespace hfv::wire {

/// The text of idl/hfv.idl, compiled in.
const std::string& WireIdl();

struct TopicSpec {
  std::string topic;      ///< "PSM1/measured_js"
  std::string type_name;  ///< DDS / IDL type name, "hfv::msg::JointState"
  dds::QosClass qos;
};

/// Every topic of common/dds/topics.hpp (dds::AllTopics), in that order.
const std::vector<TopicSpec>& AllTopics();

/// The spec of `topic`, or nullptr.
const TopicSpec* FindTopic(const std::string& topic);
/// True if `type_name` is one of the wire types (e.g. "hfv::msg::Heartbeat").
bool IsWireType(const std::string& type_name);

/// One received sample.
struct RawSample {
  size_t tap_id = 0;              ///< the id given to MakeTap
  std::vector<uint8_t> cdr;       ///< serialised payload with its encapsulation header
  int64_t stamp_ns = 0;           ///< header.stamp_ns
  uint64_t tick = 0;              ///< header.tick
  uint64_t seq = 0;               ///< header.seq
  int64_t received_steady_ns = 0; ///< CLOCK_MONOTONIC at reception (the realtime stamps' clock)
  int64_t received_wall_ns = 0;   ///< CLOCK_REALTIME at reception (the DDS source timestamps' clock)
  int64_t source_timestamp_ns = 0;///< DDS source timestamp (writer's CLOCK_REALTIME)
  uint64_t writer = 0;            ///< a hash of the publication handle (tells writers of one topic apart)
  std::array<uint8_t, 12> writer_participant{};  ///< the writer's GUID prefix (its participant)
};

using SampleHandler = std::function<void(RawSample&&)>;
/// Called before serialising (by tick) to skip samples cheaply, e.g. images outside the snapshots.
using TickFilter = std::function<bool(uint64_t tick)>;

class Tap {
 public:
  virtual ~Tap() = default;
  virtual uint64_t Received() const = 0;
  virtual uint64_t Lost() const = 0;            ///< DDS sample-lost count
  virtual uint64_t DeadlineMisses() const = 0;  ///< requested deadline missed (realtime profiles)
  virtual int MatchedWriters() const = 0;
  virtual const TopicSpec& spec() const = 0;
};

/// Of `taps`, those on the loop's streams (clock, ground truth, joints, features, filtered wrench, joint command,
/// control status, task state) without a matched writer yet, comma-separated; empty when all have one. An
/// observer started before a lockstep run (hfv-record, hfv-foxglove) says ACTIVE only then, so that a sim told
/// to await it loses none of those streams' ticks to it.
std::string MissingLoopWriters(const std::vector<std::unique_ptr<Tap>>& taps);

/// Throws dds::DdsError if the topic's type is not a wire type or the reader cannot be created.
std::unique_ptr<Tap> MakeTap(dds::Participant& participant, const TopicSpec& spec, size_t tap_id, int depth,
                             SampleHandler handler, TickFilter filter = nullptr);

class RawWriter {
 public:
  virtual ~RawWriter() = default;
  /// Publishes one payload; false if it does not deserialise as the type or the write fails.
  virtual bool Write(const uint8_t* cdr, size_t size) = 0;
  virtual int MatchedReaders() const = 0;
  virtual const TopicSpec& spec() const = 0;
};

/// `depth`: history (KEEP_LAST) of at least this many samples, so that a paced or fast replay does not
/// overwrite samples a reliable reader has not acknowledged yet.
std::unique_ptr<RawWriter> MakeRawWriter(dds::Participant& participant, const TopicSpec& spec, int depth);

/// Nanoseconds of CLOCK_MONOTONIC / CLOCK_REALTIME now.
int64_t SteadyNowNs();
int64_t WallNowNs();

}  // namespace hfv::wire
