// The in-process bus: what a Participant made with ParticipantOptions::in_process uses instead of DDS
// (hfv-inproc, docs/PERFORMANCE.md §The in-process loop).
//
// Every Writer and Reader of such a participant joins the bus's topic of its name. A write hands the message,
// by reference and in the writer's thread, to every reader of the topic (the reader copies it into its FIFO,
// or a handler reads it in place); nothing is serialised. Matching is by topic name alone: a reader has matched
// the topic's writers and a writer its readers, and both hear of every endpoint that comes or goes, as a DDS
// listener would. A writer of a durable QoS class (transient-local: the `state` profiles) keeps its last sample
// and hands it to a reader that joins later.
//
// Each topic has its own lock, held while a write is delivered and while an endpoint joins or leaves, so that no
// reader is called after it left. A reader's callback must not write to the same topic.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

namespace hfv::dds {
struct ReceiveInfo;
}

namespace hfv::dds::local {

/// The identity of an endpoint on the bus, in the shape of a Fast DDS GUID (vendor 01.0f, this process's id in
/// bytes 4-5 of the prefix, the participant's number in bytes 8-11, the endpoint's number as the entity id).
struct EndpointId {
  std::array<uint8_t, 16> guid{};
  uint64_t handle = 0;  ///< HashHandle of the guid, as ReceiveInfo::writer carries it
};

/// A new participant's number on the bus (1, 2, ...), for its endpoints' ids.
uint32_t NextParticipant();
/// The id of a new endpoint of participant `participant`.
EndpointId MakeEndpointId(uint32_t participant);

struct ReaderHook {
  EndpointId id;
  /// One written message (the writer's, by reference) and what the reader keeps with it.
  std::function<void(const void* msg, const ReceiveInfo& info)> deliver;
  /// A writer came (+1) or went (-1); `count` writers are on the topic now.
  std::function<void(int count, uint64_t writer, int change)> matched;
};

struct WriterHook {
  EndpointId id;
  bool durable = false;
  /// `count` readers are on the topic now.
  std::function<void(int count)> matched;
  /// Durable writers: hands the kept sample, if any, to `reader` (a reader that just joined).
  std::function<void(ReaderHook& reader)> replay;
};

class Topic {
 public:
  explicit Topic(std::string name) : name_(std::move(name)) {}
  const std::string& name() const { return name_; }

  void AddReader(ReaderHook* reader);
  void RemoveReader(ReaderHook* reader);
  void AddWriter(WriterHook* writer);
  void RemoveWriter(WriterHook* writer);
  /// Delivers `msg` of `writer` to every reader; `keep` (durable writers) runs under the topic's lock first, so
  /// that a reader joining now gets either this sample live or by replay, never both or neither.
  void Publish(const WriterHook& writer, const void* msg, const std::function<void()>& keep);

 private:
  std::string name_;
  std::mutex mutex_;
  std::vector<ReaderHook*> readers_;
  std::vector<WriterHook*> writers_;
};

/// The process's topic of that name (made on first use; never removed, so the reference stays valid).
Topic& GetTopic(const std::string& name);

/// The ReceiveInfo of a sample written now by `writer`.
ReceiveInfo Received(const EndpointId& writer);

}  // namespace hfv::dds::local
