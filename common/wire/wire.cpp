#include "wire/wire.hpp"

#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <hfv/msg/hfvPubSubTypes.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <ctime>

#include "dds/decode.hpp"
#include "dds/endpoint.hpp"

namespace hfv::wire {

namespace fdds = eprosima::fastdds::dds;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using dds::QosClass;
using eprosima::fastrtps::types::ReturnCode_t;

int64_t SteadyNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

int64_t WallNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

const std::vector<TopicSpec>& AllTopics() {
  static const std::vector<TopicSpec> all = [] {
    std::vector<TopicSpec> specs;
    for (const dds::TopicInfo& t : dds::AllTopics()) specs.push_back({t.name, t.type, t.qos});
    return specs;
  }();
  return all;
}

std::string MissingLoopWriters(const std::vector<std::unique_ptr<Tap>>& taps) {
  static const std::vector<std::string> streams = {dds::topics::kClock,        dds::topics::kGroundTruth,
                                                   dds::topics::kMeasuredJs,   dds::topics::kFeatures,
                                                   dds::topics::kMeasuredCf,   dds::topics::kServoJp,
                                                   dds::topics::kControlStatus, dds::topics::kTaskState};
  std::string missing;
  for (const auto& tap : taps) {
    const std::string& topic = tap->spec().topic;
    if (std::find(streams.begin(), streams.end(), topic) == streams.end() || tap->MatchedWriters() >= 1) continue;
    missing += (missing.empty() ? "" : ", ") + topic;
  }
  return missing;
}

const TopicSpec* FindTopic(const std::string& topic) {
  for (const auto& s : AllTopics()) {
    if (s.topic == topic) return &s;
  }
  return nullptr;
}

namespace {

// A KEEP_LAST endpoint of a profile keeps at least `depth` samples (reader or writer QoS alike).
template <class Qos>
void KeepAtLeast(int depth, Qos* qos) {
  if (qos->history().kind == fdds::KEEP_LAST_HISTORY_QOS && qos->history().depth < depth) {
    qos->history().depth = depth;
    qos->resource_limits().max_samples = depth;
    qos->resource_limits().max_samples_per_instance = depth;
    qos->resource_limits().allocated_samples = std::min(depth, 16);
  }
}

template <class PST>
struct Tag {
  using type = PST;
};

/// Calls f(Tag<PST>{}) for the PubSubType of `type_name`; false if it is not a wire type.
template <class F>
bool WithType(const std::string& type_name, F&& f) {
#define HFV_WIRE_TYPE(T)                    \
  if (type_name == "hfv::msg::" #T) {       \
    f(Tag<msg::T##PubSubType>{});           \
    return true;                            \
  }
  HFV_WIRE_TYPE(Clock)
  HFV_WIRE_TYPE(JointState)
  HFV_WIRE_TYPE(JointCommand)
  HFV_WIRE_TYPE(CartesianPose)
  HFV_WIRE_TYPE(RawWrench)
  HFV_WIRE_TYPE(FilteredWrench)
  HFV_WIRE_TYPE(CameraImage)
  HFV_WIRE_TYPE(Features)
  HFV_WIRE_TYPE(SpotTargets)
  HFV_WIRE_TYPE(ControlStatus)
  HFV_WIRE_TYPE(IkStatus)
  HFV_WIRE_TYPE(Directive)
  HFV_WIRE_TYPE(TaskState)
  HFV_WIRE_TYPE(LandmarkColours)
  HFV_WIRE_TYPE(GroundTruth)
  HFV_WIRE_TYPE(SimStatus)
  HFV_WIRE_TYPE(Heartbeat)
  HFV_WIRE_TYPE(ForceTare)
  HFV_WIRE_TYPE(OperatorCommand)
#undef HFV_WIRE_TYPE
  return false;
}

template <class PST>
class TapImpl final : public Tap, private fdds::DataReaderListener {
 public:
  using Msg = typename PST::type;

  TapImpl(dds::Participant& participant, const TopicSpec& spec, size_t tap_id, int depth, SampleHandler handler,
          TickFilter filter)
      : participant_(participant),
        spec_(spec),
        tap_id_(tap_id),
        handler_(std::move(handler)),
        filter_(std::move(filter)),
        scratch_(std::make_unique<Msg>()) {
    const std::string profile = participant.Profile(spec.qos);
    if (participant.in_process()) {
      // The bus hands every sample over as it is written: no history to widen.
      const auto own = dds::local::MakeEndpointId(participant.local_number()).guid;
      std::copy(own.begin(), own.begin() + 12, own_prefix_.begin());
      local_reader_ = std::make_unique<dds::TakeReader<PST>>(
          participant, spec.topic, profile,
          [this](const Msg& m, const dds::ReceiveInfo& ri) { Take(m, ri.writer_guid, ri.source_timestamp_ns); });
      return;
    }
    auto* topic = participant.GetGuardedTopic<PST>(spec.topic);
    fdds::DataReaderQos qos;
    if (participant.subscriber()->get_datareader_qos_from_profile(profile, qos) != ReturnCode_t::RETCODE_OK) {
      throw dds::DdsError("QoS profile '" + profile + "' not found");
    }
    KeepAtLeast(depth, &qos);
    const auto& prefix = participant.get()->guid().guidPrefix;
    std::copy(prefix.value, prefix.value + 12, own_prefix_.begin());
    reader_ = participant.subscriber()->create_datareader(topic, qos, this);
    if (reader_ == nullptr) throw dds::DdsError("cannot create a reader on '" + spec.topic + "'");
  }
  ~TapImpl() override {
    local_reader_.reset();
    if (reader_ == nullptr) return;
    reader_->set_listener(nullptr);
    participant_.subscriber()->delete_datareader(reader_);
  }

  uint64_t Received() const override { return received_.load(); }
  uint64_t Lost() const override { return lost_.load(); }
  uint64_t DeadlineMisses() const override { return deadline_misses_.load(); }
  int MatchedWriters() const override {
    return local_reader_ != nullptr ? local_reader_->counters().matched.load() : matched_.load();
  }
  const TopicSpec& spec() const override { return spec_; }

 private:
  void on_data_available(fdds::DataReader* reader) override {
    fdds::SampleInfo info;
    for (int n = 0; n < 4096; ++n) {
      if (reader->take_next_sample(scratch_.get(), &info) != ReturnCode_t::RETCODE_OK) break;
      if (!info.valid_data) continue;
      std::array<uint8_t, 16> guid{};
      for (size_t i = 0; i < guid.size(); ++i) guid[i] = info.publication_handle.value[i];
      Take(*scratch_, guid, info.source_timestamp.to_ns());
    }
  }
  // One sample of the writer `guid` (its publication handle's bytes).
  void Take(const Msg& msg, const std::array<uint8_t, 16>& guid, int64_t source_timestamp_ns) {
    // The tool's own samples (e.g. hfv-record's heartbeat, stamped on its own clock) are not part of the run.
    // The writer's GUID: its first 12 bytes are the writer's participant.
    if (std::equal(own_prefix_.begin(), own_prefix_.end(), guid.begin())) return;
    const int64_t steady = SteadyNowNs();
    const int64_t wall = WallNowNs();
    received_++;
    const auto& h = msg.header();
    if (filter_ && !filter_(h.tick())) return;
    RawSample s;
    s.tap_id = tap_id_;
    s.stamp_ns = h.stamp_ns();
    s.tick = h.tick();
    s.seq = h.seq();
    s.received_steady_ns = steady;
    s.received_wall_ns = wall;
    s.source_timestamp_ns = source_timestamp_ns;
    s.writer = HashGuid(guid);
    std::copy(guid.begin(), guid.begin() + 12, s.writer_participant.begin());
    // serialize() takes a non-const pointer but only reads the sample.
    void* data = const_cast<Msg*>(&msg);
    eprosima::fastrtps::rtps::SerializedPayload_t payload(type_.getSerializedSizeProvider(data)());
    if (!type_.serialize(data, &payload)) return;
    s.cdr.assign(payload.data, payload.data + payload.length);
    handler_(std::move(s));
  }
  static uint64_t HashGuid(const std::array<uint8_t, 16>& guid) {
    eprosima::fastrtps::rtps::InstanceHandle_t h;
    for (size_t i = 0; i < guid.size(); ++i) h.value[i] = guid[i];
    return dds::HashHandle(h);
  }
  void on_subscription_matched(fdds::DataReader*, const fdds::SubscriptionMatchedStatus& st) override {
    matched_ = st.current_count;
  }
  void on_sample_lost(fdds::DataReader*, const fdds::SampleLostStatus& st) override { lost_ = st.total_count; }
  void on_requested_deadline_missed(fdds::DataReader*, const fdds::RequestedDeadlineMissedStatus&) override {
    deadline_misses_++;
  }

  dds::Participant& participant_;
  TopicSpec spec_;
  size_t tap_id_;
  SampleHandler handler_;
  TickFilter filter_;
  PST type_;
  std::unique_ptr<Msg> scratch_;  // listener thread only (0.9 MB for an image)
  std::array<uint8_t, 12> own_prefix_{};
  fdds::DataReader* reader_ = nullptr;
  std::unique_ptr<dds::TakeReader<PST>> local_reader_;  // in process: the bus instead of reader_
  std::atomic<uint64_t> received_{0}, lost_{0}, deadline_misses_{0};
  std::atomic<int> matched_{0};
};

template <class PST>
class RawWriterImpl final : public RawWriter {
 public:
  using Msg = typename PST::type;
  RawWriterImpl(dds::Participant& participant, const TopicSpec& spec, int depth)
      : participant_(participant), spec_(spec), msg_(std::make_unique<Msg>()) {
    const std::string profile = participant.Profile(spec.qos);
    if (participant.in_process()) {
      local_writer_ = std::make_unique<dds::Writer<PST>>(participant, spec.topic, profile);
      return;
    }
    auto* topic = participant.GetGuardedTopic<PST>(spec.topic);
    fdds::DataWriterQos qos;
    if (participant.publisher()->get_datawriter_qos_from_profile(profile, qos) != ReturnCode_t::RETCODE_OK) {
      throw dds::DdsError("QoS profile '" + profile + "' not found");
    }
    KeepAtLeast(depth, &qos);
    writer_ = participant.publisher()->create_datawriter(topic, qos, nullptr);
    if (writer_ == nullptr) throw dds::DdsError("cannot create a writer on '" + spec.topic + "'");
  }
  ~RawWriterImpl() override {
    if (writer_ != nullptr) participant_.publisher()->delete_datawriter(writer_);
  }

  bool Write(const uint8_t* cdr, size_t size) override {
    if (!dds::DeserializeBytes(type_, cdr, size, *msg_)) return false;
    return local_writer_ != nullptr ? local_writer_->WriteRaw(*msg_) : writer_->write(msg_.get());
  }
  int MatchedReaders() const override {
    if (local_writer_ != nullptr) return local_writer_->counters().matched.load();
    fdds::PublicationMatchedStatus st;
    writer_->get_publication_matched_status(st);
    return st.current_count;
  }
  const TopicSpec& spec() const override { return spec_; }

 private:
  dds::Participant& participant_;
  TopicSpec spec_;
  PST type_;
  fdds::DataWriter* writer_ = nullptr;
  std::unique_ptr<dds::Writer<PST>> local_writer_;  // in process: the bus instead of writer_
  std::unique_ptr<Msg> msg_;
};

}  // namespace

bool IsWireType(const std::string& type_name) {
  return WithType(type_name, [](auto) {});
}

std::unique_ptr<Tap> MakeTap(dds::Participant& participant, const TopicSpec& spec, size_t tap_id, int depth,
                             SampleHandler handler, TickFilter filter) {
  std::unique_ptr<Tap> tap;
  const bool known = WithType(spec.type_name, [&](auto tag) {
    using PST = typename decltype(tag)::type;
    tap = std::make_unique<TapImpl<PST>>(participant, spec, tap_id, depth, std::move(handler), std::move(filter));
  });
  if (!known) throw dds::DdsError("topic '" + spec.topic + "': '" + spec.type_name + "' is not an hfv wire type");
  return tap;
}

std::unique_ptr<RawWriter> MakeRawWriter(dds::Participant& participant, const TopicSpec& spec, int depth) {
  std::unique_ptr<RawWriter> w;
  const bool known = WithType(spec.type_name, [&](auto tag) {
    using PST = typename decltype(tag)::type;
    w = std::make_unique<RawWriterImpl<PST>>(participant, spec, depth);
  });
  if (!known) throw dds::DdsError("topic '" + spec.topic + "': '" + spec.type_name + "' is not an hfv wire type");
  return w;
}

}  // namespace hfv::wire
