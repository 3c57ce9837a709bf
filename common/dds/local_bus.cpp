// See local_bus.hpp.
#include "dds/local_bus.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <memory>

#include "dds/endpoint.hpp"

namespace hfv::dds::local {
namespace {

std::atomic<uint32_t> g_participants{0};
std::atomic<uint32_t> g_endpoints{0};

uint64_t Fnv(const std::array<uint8_t, 16>& bytes) {
  uint64_t v = 1469598103934665603ull;
  for (uint8_t b : bytes) v = (v ^ b) * 1099511628211ull;
  return v;
}

}  // namespace

uint32_t NextParticipant() { return ++g_participants; }

EndpointId MakeEndpointId(uint32_t participant) {
  EndpointId id;
  const auto pid = static_cast<uint32_t>(getpid());
  const uint32_t entity = ++g_endpoints;
  id.guid = {0x01, 0x0f, 0x00, 0x00, static_cast<uint8_t>(pid & 0xff), static_cast<uint8_t>((pid >> 8) & 0xff),
             0x00, 0x00, static_cast<uint8_t>(participant >> 24), static_cast<uint8_t>(participant >> 16),
             static_cast<uint8_t>(participant >> 8), static_cast<uint8_t>(participant),
             static_cast<uint8_t>(entity >> 24), static_cast<uint8_t>(entity >> 16),
             static_cast<uint8_t>(entity >> 8), static_cast<uint8_t>(entity)};
  id.handle = Fnv(id.guid);
  return id;
}

void Topic::AddReader(ReaderHook* reader) {
  std::lock_guard<std::mutex> lock(mutex_);
  readers_.push_back(reader);
  const int readers = static_cast<int>(readers_.size());
  int writers = 0;
  for (WriterHook* w : writers_) {
    reader->matched(++writers, w->id.handle, +1);
    w->matched(readers);
  }
  for (WriterHook* w : writers_) {
    if (w->durable && w->replay) w->replay(*reader);
  }
}

void Topic::RemoveReader(ReaderHook* reader) {
  std::lock_guard<std::mutex> lock(mutex_);
  readers_.erase(std::remove(readers_.begin(), readers_.end(), reader), readers_.end());
  for (WriterHook* w : writers_) w->matched(static_cast<int>(readers_.size()));
}

void Topic::AddWriter(WriterHook* writer) {
  std::lock_guard<std::mutex> lock(mutex_);
  writers_.push_back(writer);
  writer->matched(static_cast<int>(readers_.size()));
  for (ReaderHook* r : readers_) r->matched(static_cast<int>(writers_.size()), writer->id.handle, +1);
}

void Topic::RemoveWriter(WriterHook* writer) {
  std::lock_guard<std::mutex> lock(mutex_);
  writers_.erase(std::remove(writers_.begin(), writers_.end(), writer), writers_.end());
  for (ReaderHook* r : readers_) r->matched(static_cast<int>(writers_.size()), writer->id.handle, -1);
}

void Topic::Publish(const WriterHook& writer, const void* msg, const std::function<void()>& keep) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (keep) keep();
  if (readers_.empty()) return;
  const ReceiveInfo info = Received(writer.id);
  for (ReaderHook* r : readers_) r->deliver(msg, info);
}

Topic& GetTopic(const std::string& name) {
  static std::mutex mutex;
  static std::map<std::string, std::unique_ptr<Topic>> topics;
  std::lock_guard<std::mutex> lock(mutex);
  auto& slot = topics[name];
  if (!slot) slot = std::make_unique<Topic>(name);
  return *slot;
}

ReceiveInfo Received(const EndpointId& writer) {
  ReceiveInfo info;
  info.received = std::chrono::steady_clock::now();
  info.source_timestamp_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count();
  info.writer = writer.handle;
  info.writer_guid = writer.guid;
  return info;
}

}  // namespace hfv::dds::local
