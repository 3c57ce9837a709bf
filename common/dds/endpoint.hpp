// Typed writer and reader helpers over Participant (docs/METHOD.md §Safety, §Network, STYLE 5-7).
//
// - Entities are created from named QoS profiles ("<clock mode>.<class>", configs/dds/hfv_profiles.xml).
// - Reader callbacks only store: every sample goes into a bounded FIFO and a latest-value slot; the owner's
//   step reads them.
// - Malformed payloads: fastddsgen 2.3's deserialisers only catch NotEnoughMemoryException, and a change whose
//   deserialiser throws stays at the head of the reader's history (every later take throws again). Types are
//   therefore registered through detail::GuardedType, whose deserialiser catches every Fast CDR exception and
//   reports failure, so Fast DDS drops that change; the failure is counted.
// - Matching is awaited on matched status with a timeout, never with a fixed sleep.
// - Incompatible QoS, deadline misses, lost samples and liveliness changes are counted, never silent.
//
// `PST` is a fastddsgen PubSubType (e.g. hfv::msg::JointStatePubSubType); its `type` is the message class.
#pragma once

#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/core/LoanableSequence.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "dds/local_bus.hpp"
#include "dds/participant.hpp"

namespace hfv::dds {

/// Event counters of one endpoint (read from any thread).
struct EndpointCounters {
  std::atomic<uint64_t> samples{0};           // written or received
  std::atomic<uint64_t> bad_samples{0};       // reader: rejected by the validator (see Reader::BadSamples)
  std::atomic<uint64_t> lost_samples{0};      // reader: on_sample_lost
  std::atomic<uint64_t> dropped_samples{0};   // reader: FIFO overflow (oldest dropped)
  std::atomic<uint64_t> deadline_misses{0};
  std::atomic<uint64_t> incompatible_qos{0};
  std::atomic<uint64_t> liveliness_changes{0};  // reader: writers lost liveliness; writer: liveliness lost
  std::atomic<int> matched{0};
};

namespace detail {
bool WaitMatched(std::mutex& m, std::condition_variable& cv, const std::atomic<int>& matched, int count,
                 std::chrono::milliseconds timeout);
void LogEvent(const std::string& topic, const std::string& what);
}  // namespace detail

template <class PST>
class Writer : private eprosima::fastdds::dds::DataWriterListener {
 public:
  using Msg = typename PST::type;

  /// Throws DdsError if the topic or writer cannot be created (e.g. unknown profile).
  Writer(Participant& participant, const std::string& topic, const std::string& qos_profile)
      : participant_(participant), topic_name_(topic) {
    participant.RegisterEndpoint(topic, /*write=*/true, &counters_.matched);
    if (participant.in_process()) {
      JoinLocal(qos_profile);
      return;
    }
    auto* t = participant.GetGuardedTopic<PST>(topic);
    writer_ = participant.publisher()->create_datawriter_with_profile(t, qos_profile, this);
    if (writer_ == nullptr) {
      participant.UnregisterEndpoint(&counters_.matched);
      throw DdsError("cannot create writer on '" + topic + "' with QoS profile '" + qos_profile + "'");
    }
  }
  /// On a topic of the table (topics.hpp), with its QoS class in the participant's clock mode.
  Writer(Participant& participant, const Topic<PST>& topic)
      : Writer(participant, topic.name, participant.Profile(topic.qos)) {}
  ~Writer() override {
    if (local_topic_ != nullptr) local_topic_->RemoveWriter(&hook_);
    if (writer_ != nullptr) participant_.publisher()->delete_datawriter(writer_);
    participant_.UnregisterEndpoint(&counters_.matched);
  }
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// Sets header().seq to this writer's next sequence number and publishes. Returns false on failure.
  bool Write(Msg& msg) {
    msg.header().seq(seq_++);
    const bool ok = Guarded(&msg);
    if (ok) counters_.samples++;
    return ok;
  }

  /// Publishes without touching the header (replay, tests).
  bool WriteRaw(Msg& msg) { return Guarded(&msg); }

  /// Zero-copy publication of a large plain type (e.g. CameraImage): borrows a sample from the writer's pool
  /// (in shared memory when data-sharing is on), lets `fill(Msg&)` build it in place, sets header().seq and
  /// publishes it. When the writer cannot lend (type not plain, data-sharing off, pool exhausted), `fill`
  /// runs on `fallback` instead and that is written (one serialisation copy). Returns false if the write
  /// failed. LoanedWrites() counts the samples that went the zero-copy way.
  template <class Fill>
  bool WriteLoaned(Fill&& fill, Msg& fallback) {
    void* sample = nullptr;
    if (writer_ != nullptr &&
        writer_->loan_sample(sample) == eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK && sample != nullptr) {
      Msg& msg = *static_cast<Msg*>(sample);
      fill(msg);
      msg.header().seq(seq_++);
      if (Guarded(sample)) {
        counters_.samples++;
        loaned_writes_++;
        return true;
      }
      writer_->discard_loan(sample);
      return false;
    }
    fill(fallback);
    return Write(fallback);
  }
  uint64_t LoanedWrites() const { return loaned_writes_; }
  /// Writes that threw inside Fast DDS (counted, and the first one logged) instead of ending the process.
  uint64_t WriteErrors() const { return write_errors_.load(); }

  /// Waits until at least `count` readers are matched. Returns false on timeout.
  bool WaitForMatched(int count, std::chrono::milliseconds timeout) {
    return detail::WaitMatched(mutex_, cv_, counters_.matched, count, timeout);
  }

  void AssertLiveliness() {
    if (writer_ != nullptr) writer_->assert_liveliness();
  }
  const EndpointCounters& counters() const { return counters_; }
  eprosima::fastdds::dds::DataWriter* get() const { return writer_; }
  const std::string& topic() const { return topic_name_; }

 private:
  void on_publication_matched(eprosima::fastdds::dds::DataWriter*,
                              const eprosima::fastdds::dds::PublicationMatchedStatus& status) override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      counters_.matched = status.current_count;
    }
    cv_.notify_all();
  }
  void on_offered_deadline_missed(eprosima::fastdds::dds::DataWriter*,
                                  const eprosima::fastdds::dds::OfferedDeadlineMissedStatus&) override {
    counters_.deadline_misses++;
  }
  void on_offered_incompatible_qos(eprosima::fastdds::dds::DataWriter*,
                                   const eprosima::fastdds::dds::OfferedIncompatibleQosStatus& status) override {
    counters_.incompatible_qos++;
    detail::LogEvent(topic_name_, "writer: incompatible QoS offered (policy id " +
                                      std::to_string(status.last_policy_id) + ")");
  }
  void on_liveliness_lost(eprosima::fastdds::dds::DataWriter*,
                          const eprosima::fastdds::dds::LivelinessLostStatus&) override {
    counters_.liveliness_changes++;
  }

  Participant& participant_;
  std::string topic_name_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
  // DataWriter::write, which can throw: Fast DDS 2.9.1 locks the data-sharing notification of each reader with
  // a timed interprocess mutex and throws boost::interprocess::interprocess_exception when the lock times out
  // (a reader process SIGSTOPped or killed while holding it, docs/FAULTS.md). Such a write fails.
  bool Guarded(void* sample) {
    if (local_topic_ != nullptr) {
      const Msg& msg = *static_cast<const Msg*>(sample);
      if (!hook_.durable) {
        local_topic_->Publish(hook_, sample, nullptr);
      } else {
        local_topic_->Publish(hook_, sample, [&] {
          if (kept_ == nullptr) kept_ = std::make_unique<Msg>();
          *kept_ = msg;
        });
      }
      return true;
    }
    try {
      return writer_->write(sample);
    } catch (const std::exception& e) {
      if (write_errors_++ == 0) detail::LogEvent(topic_name_, std::string("writer: write threw: ") + e.what());
      return false;
    }
  }

  // In process (Participant::in_process): the bus's topic, this writer on it, and a durable writer's last sample
  // (read and written under the topic's lock only).
  void JoinLocal(const std::string& qos_profile) {
    hook_.id = local::MakeEndpointId(participant_.local_number());
    hook_.durable = participant_.DurableWriterProfile(qos_profile);
    hook_.matched = [this](int count) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        counters_.matched = count;
      }
      cv_.notify_all();
    };
    hook_.replay = [this](local::ReaderHook& reader) {
      if (kept_ != nullptr) reader.deliver(kept_.get(), local::Received(hook_.id));
    };
    local_topic_ = &local::GetTopic(topic_name_);
    local_topic_->AddWriter(&hook_);
  }
  local::Topic* local_topic_ = nullptr;
  local::WriterHook hook_;
  std::unique_ptr<Msg> kept_;

  uint64_t seq_ = 0;
  uint64_t loaned_writes_ = 0;
  std::atomic<uint64_t> write_errors_{0};
  EndpointCounters counters_;
  std::mutex mutex_;
  std::condition_variable cv_;
};

/// Meta data kept with a received sample.
struct ReceiveInfo {
  std::chrono::steady_clock::time_point received;  // local reception time
  int64_t source_timestamp_ns = 0;                 // DDS source timestamp
  uint64_t writer = 0;                             // HashHandle of the writer: tells two writers of a topic apart
  std::array<uint8_t, 16> writer_guid{};           // the writer's GUID (prefix: vendor, host, pid, participant)
};

/// Age of a sample by its arrival [ns]: `now` minus when this reader received it (ReceiveInfo::received, taken on
/// the local steady clock as the sample arrived). The sender's clocks (header stamps, the DDS source timestamp) play
/// no part, so a sender whose clock is skewed or on another host is judged the same. Real-time safe.
inline int64_t ArrivalAgeNs(const ReceiveInfo& info,
                            std::chrono::steady_clock::time_point now = std::chrono::steady_clock::now()) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(now - info.received).count();
}

/// The writer's GUID as text: the 12 bytes of its participant's prefix in three groups of 4, '|', the 4 of its
/// entity id, in hex ("010f7f01.6c5847bf.00000000|00000203").
std::string GuidText(const std::array<uint8_t, 16>& guid);
/// For a Fast DDS 2.x participant (vendor 01.0f): the writer's process id modulo 65536, which its GUID prefix
/// carries in bytes 4-5 (little-endian; bytes 2-3 are its host's, 6-7 random); -1 for another vendor.
long GuidPid(const std::array<uint8_t, 16>& guid);
/// A writer as a log line or a status names it: "pid N, writer GUID" with the process id its participant announced
/// (AnnouncedPid), else "pid16 N, writer GUID" from the GUID's layout (GuidPid), else "pid unknown, writer GUID".
std::string WriterName(const std::array<uint8_t, 16>& guid);

/// A 64-bit FNV-1a hash of a DDS instance handle (for an endpoint: its GUID).
inline uint64_t HashHandle(const eprosima::fastrtps::rtps::InstanceHandle_t& h) {
  uint64_t v = 1469598103934665603ull;
  for (size_t i = 0; i < 16; ++i) v = (v ^ static_cast<uint8_t>(h.value[i])) * 1099511628211ull;
  return v;
}

namespace detail {
/// What every hfv reader's listener does besides taking data: matching (with a wait), deadline misses, lost
/// samples, incompatible QoS and liveliness changes, all counted (and the QoS mismatch logged).
class ReaderEvents : public eprosima::fastdds::dds::DataReaderListener {
 public:
  explicit ReaderEvents(std::string topic) : topic_name_(std::move(topic)) {}
  ~ReaderEvents() override {
    LeaveLocal();
    if (registered_ != nullptr) registered_->UnregisterEndpoint(&counters_.matched);
  }
  bool WaitForMatched(int count, std::chrono::milliseconds timeout) {
    return WaitMatched(match_mutex_, match_cv_, counters_.matched, count, timeout);
  }
  const EndpointCounters& counters() const { return counters_; }
  const std::string& topic() const { return topic_name_; }
  /// Whether the writer (ReceiveInfo::writer) is matched now: false once it left (its participant ended or was
  /// dropped at its lease).
  bool WriterMatched(uint64_t writer) const {
    std::lock_guard<std::mutex> lock(match_mutex_);
    return std::find(matched_writers_.begin(), matched_writers_.end(), writer) != matched_writers_.end();
  }

 protected:
  /// What every reader does with a taken sample before handing it on: none for a sample without data (a
  /// disposal), none and counted as bad when `validator` rejects it, else counted and stamped.
  template <class Msg, class Validator>
  std::optional<ReceiveInfo> Accept(const Msg& msg, const eprosima::fastdds::dds::SampleInfo& info,
                                    const Validator& validator) {
    if (!info.valid_data) return std::nullopt;
    if (validator && !validator(msg)) {
      counters_.bad_samples++;
      return std::nullopt;
    }
    counters_.samples++;
    ReceiveInfo ri;
    ri.received = std::chrono::steady_clock::now();
    ri.source_timestamp_ns = info.source_timestamp.to_ns();
    ri.writer = HashHandle(info.publication_handle);
    for (size_t i = 0; i < ri.writer_guid.size(); ++i) ri.writer_guid[i] = info.publication_handle.value[i];
    return ri;
  }

  /// The bus's form of Accept (no DDS sample info): false for a sample the validator rejects (counted as bad).
  template <class Msg, class Validator>
  bool AcceptLocal(const Msg& msg, const Validator& validator) {
    if (validator && !validator(msg)) {
      counters_.bad_samples++;
      return false;
    }
    counters_.samples++;
    return true;
  }

  void on_subscription_matched(eprosima::fastdds::dds::DataReader*,
                               const eprosima::fastdds::dds::SubscriptionMatchedStatus& status) override {
    Matched(status.current_count, HashHandle(status.last_publication_handle), status.current_count_change);
  }
  void Matched(int count, uint64_t writer, int change) {
    {
      std::lock_guard<std::mutex> lock(match_mutex_);
      counters_.matched = count;
      auto it = std::find(matched_writers_.begin(), matched_writers_.end(), writer);
      if (change > 0 && it == matched_writers_.end()) matched_writers_.push_back(writer);
      if (change < 0 && it != matched_writers_.end()) matched_writers_.erase(it);
    }
    match_cv_.notify_all();
  }

  /// In process: joins the bus's topic of this reader; `deliver` gets each written message. The subclass's
  /// constructor calls it last and LeaveLocal() first in its destructor (as Open and Close for DDS).
  void JoinLocal(Participant& participant, std::function<void(const void*, const ReceiveInfo&)> deliver) {
    hook_.id = local::MakeEndpointId(participant.local_number());
    hook_.deliver = std::move(deliver);
    hook_.matched = [this](int count, uint64_t writer, int change) { Matched(count, writer, change); };
    local_topic_ = &local::GetTopic(topic_name_);
    local_topic_->AddReader(&hook_);
  }
  /// Leaves the bus (returns once no delivery to this reader runs); a no-op when not on it.
  void LeaveLocal() {
    if (local_topic_ == nullptr) return;
    local_topic_->RemoveReader(&hook_);
    local_topic_ = nullptr;
  }
  void on_requested_deadline_missed(eprosima::fastdds::dds::DataReader*,
                                    const eprosima::fastdds::dds::RequestedDeadlineMissedStatus&) override {
    // Logged at the 1st, 10th, 100th, ... miss: which stream was late, without a line per period of an outage.
    const uint64_t n = ++counters_.deadline_misses;
    uint64_t p = 1;
    while (p < n && p <= UINT64_MAX / 10) p *= 10;
    if (p == n) LogEvent(topic_name_, "reader: requested deadline missed (" + std::to_string(n) + " so far)");
  }
  void on_requested_incompatible_qos(eprosima::fastdds::dds::DataReader*,
                                     const eprosima::fastdds::dds::RequestedIncompatibleQosStatus& status) override {
    counters_.incompatible_qos++;
    LogEvent(topic_name_, "reader: incompatible QoS requested (policy id " + std::to_string(status.last_policy_id) +
                              ")");
  }
  void on_sample_lost(eprosima::fastdds::dds::DataReader*,
                      const eprosima::fastdds::dds::SampleLostStatus& status) override {
    counters_.lost_samples = status.total_count;
  }
  void on_liveliness_changed(eprosima::fastdds::dds::DataReader*,
                             const eprosima::fastdds::dds::LivelinessChangedStatus& status) override {
    if (status.not_alive_count_change > 0) counters_.liveliness_changes++;
  }

  std::string topic_name_;
  EndpointCounters counters_;
  mutable std::mutex match_mutex_;
  std::condition_variable match_cv_;
  std::vector<uint64_t> matched_writers_;  // HashHandle of each matched writer, under match_mutex_
  local::Topic* local_topic_ = nullptr;    // in process: the bus's topic
  local::ReaderHook hook_;

  /// The subclass's constructor, first: the reader is on `participant`'s list (Participant::RegisterEndpoint).
  void RegisterWith(Participant& participant) {
    participant.RegisterEndpoint(topic_name_, /*write=*/false, &counters_.matched);
    registered_ = &participant;
  }

 private:
  Participant* registered_ = nullptr;
};
}  // namespace detail

template <class PST>
class Reader : public detail::ReaderEvents {
 public:
  using Msg = typename PST::type;
  /// Optional check run on each sample in the listener (e.g. finiteness); false: counted as bad and dropped.
  using Validator = std::function<bool(const Msg&)>;

  /// `fifo_capacity`: received samples kept for Pop() (oldest dropped and counted beyond it).
  Reader(Participant& participant, const std::string& topic, const std::string& qos_profile,
         size_t fifo_capacity = 64, Validator validator = nullptr)
      : ReaderEvents(topic), participant_(participant), capacity_(fifo_capacity), validator_(std::move(validator)) {
    RegisterWith(participant);
    type_failures_ = &participant.DeserializeFailures(PST().getName());
    if (participant.in_process()) {
      JoinLocal(participant, [this](const void* msg, const ReceiveInfo& ri) {
        const Msg& m = *static_cast<const Msg*>(msg);
        if (AcceptLocal(m, validator_)) Keep(m, ri);
      });
      return;
    }
    auto* t = participant.GetGuardedTopic<PST>(topic);
    reader_ = participant.subscriber()->create_datareader_with_profile(t, qos_profile, this);
    if (reader_ == nullptr) {
      throw DdsError("cannot create reader on '" + topic + "' with QoS profile '" + qos_profile + "'");
    }
  }
  /// On a topic of the table (topics.hpp), with its QoS class in the participant's clock mode.
  Reader(Participant& participant, const Topic<PST>& topic, size_t fifo_capacity = 64, Validator validator = nullptr)
      : Reader(participant, topic.name, participant.Profile(topic.qos), fifo_capacity, std::move(validator)) {}
  ~Reader() override {
    LeaveLocal();
    if (reader_ != nullptr) {
      reader_->set_listener(nullptr);
      participant_.subscriber()->delete_datareader(reader_);
    }
  }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  /// The newest valid sample, if any.
  bool Latest(Msg& out, ReceiveInfo* info = nullptr) const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!latest_) return false;
    out = *latest_;
    if (info != nullptr) *info = latest_info_;
    return true;
  }

  /// Removes and returns the oldest queued sample.
  bool Pop(Msg& out, ReceiveInfo* info = nullptr) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (fifo_.empty()) return false;
    out = std::move(fifo_.front().first);
    if (info != nullptr) *info = fifo_.front().second;
    fifo_.pop_front();
    return true;
  }

  /// Waits up to `timeout` for a queued sample and pops it.
  bool PopWait(Msg& out, std::chrono::milliseconds timeout, ReceiveInfo* info = nullptr) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return !fifo_.empty() || interrupted_; })) return false;
    if (fifo_.empty()) return false;
    out = std::move(fifo_.front().first);
    if (info != nullptr) *info = fifo_.front().second;
    fifo_.pop_front();
    return true;
  }

  /// Pops queued samples until one satisfies `pred` (older ones are discarded) or `timeout` passes.
  template <class Pred>
  bool PopUntil(Msg& out, Pred pred, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      while (!fifo_.empty()) {
        bool match = pred(fifo_.front().first);
        if (match) {
          out = std::move(fifo_.front().first);
          fifo_.pop_front();
          return true;
        }
        fifo_.pop_front();
      }
      if (interrupted_) return false;
      if (cv_.wait_until(lock, deadline) == std::cv_status::timeout && fifo_.empty()) return false;
    }
  }

  size_t Queued() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return fifo_.size();
  }

  /// Wakes every waiter (shutdown).
  void Interrupt() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      interrupted_ = true;
    }
    cv_.notify_all();
  }


  /// Samples dropped as bad: rejected by the validator, plus the malformed payloads of this type that this
  /// participant failed to deserialise (counted per type, across its readers).
  uint64_t BadSamples() const { return counters_.bad_samples.load() + type_failures_->load(); }
  eprosima::fastdds::dds::DataReader* get() const { return reader_; }

  /// One writer only (a command path: the target pose at hfv-ik, the directive at hfv-controller and hfv-ik): from
  /// now on the writer of the first sample taken is latched, by GUID, and samples of any other writer are dropped
  /// in the listener and counted (ForeignSamples(); the last such writer in ForeignWriter()). The latch moves only
  /// when the latched writer is no longer matched (its process ended), or on ReleaseWriter().
  void AcceptOneWriter() {
    std::lock_guard<std::mutex> lock(mutex_);
    one_writer_ = true;
  }
  /// Forgets the latched writer: the next sample's writer is latched (an operator's clear).
  void ReleaseWriter() {
    std::lock_guard<std::mutex> lock(mutex_);
    latched_ = false;
  }
  uint64_t ForeignSamples() const { return foreign_samples_.load(); }
  /// The writer of the last dropped sample (all zero if none).
  std::array<uint8_t, 16> ForeignWriter() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return foreign_guid_;
  }

 private:
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override {
    eprosima::fastdds::dds::SampleInfo info;
    // Bounded: a listener call never spins forever, whatever the history holds.
    for (int taken = 0; taken < 4096; ++taken) {
      // Never throws: the type is a detail::GuardedType, whose failed deserialisations Fast DDS drops.
      if (reader->take_next_sample(&scratch_, &info) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) break;
      const std::optional<ReceiveInfo> ri = Accept(scratch_, info, validator_);
      if (ri) Keep(scratch_, *ri);
    }
  }

  // One accepted sample: the one-writer latch, then the latest slot and the FIFO.
  void Keep(const Msg& msg, const ReceiveInfo& ri) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (one_writer_) {
        if (latched_ && ri.writer != writer_ && !WriterMatched(writer_)) latched_ = false;  // it left
        if (!latched_) {
          latched_ = true;
          writer_ = ri.writer;
        } else if (ri.writer != writer_) {
          foreign_guid_ = ri.writer_guid;
          foreign_samples_++;
          return;
        }
      }
      latest_ = msg;
      latest_info_ = ri;
      if (capacity_ > 0) {
        if (fifo_.size() >= capacity_) {
          fifo_.pop_front();
          counters_.dropped_samples++;
        }
        fifo_.emplace_back(msg, ri);
      }
    }
    cv_.notify_all();
  }

  Participant& participant_;
  size_t capacity_;
  Validator validator_;
  const std::atomic<uint64_t>* type_failures_ = nullptr;
  eprosima::fastdds::dds::DataReader* reader_ = nullptr;
  Msg scratch_;  // listener thread only
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::optional<Msg> latest_;
  ReceiveInfo latest_info_;
  std::deque<std::pair<Msg, ReceiveInfo>> fifo_;
  bool interrupted_ = false;
  bool one_writer_ = false, latched_ = false;  // AcceptOneWriter(), under mutex_
  uint64_t writer_ = 0;
  std::array<uint8_t, 16> foreign_guid_{};
  std::atomic<uint64_t> foreign_samples_{0};
};

namespace detail {
/// What LoanReader and TakeReader share: the reader on a guarded topic, a validator, a handler called on the
/// listener thread for each valid sample, the counters. Subclasses take samples in on_data_available() and
/// pass each to Deliver().
///
/// The DDS reader, whose listener is this object, exists only while the subclass does: the subclass calls
/// Open() as the last step of its constructor and Close() as the first of its destructor. A reader made in
/// this constructor could call on_data_available() before the subclass's members exist (a data-sharing writer
/// can have a sample ready at once), or after they are gone. Close() returns once no callback runs: deleting the reader waits for its listener.
template <class PST>
class HandlerReader : public ReaderEvents {
 public:
  using Msg = typename PST::type;
  using Handler = std::function<void(const Msg&, const ReceiveInfo&)>;
  using Validator = std::function<bool(const Msg&)>;

  HandlerReader(Participant& participant, const std::string& topic, const std::string& qos_profile, Handler handler,
                Validator validator)
      : ReaderEvents(topic),
        participant_(participant),
        topic_(participant.in_process() ? nullptr : participant.GetGuardedTopic<PST>(topic)),
        qos_profile_(qos_profile),
        handler_(std::move(handler)),
        validator_(std::move(validator)),
        type_failures_(&participant.DeserializeFailures(PST().getName())) {
    RegisterWith(participant);
  }
  ~HandlerReader() override { Close(); }
  HandlerReader(const HandlerReader&) = delete;
  HandlerReader& operator=(const HandlerReader&) = delete;

  uint64_t BadSamples() const { return counters_.bad_samples.load() + type_failures_->load(); }
  eprosima::fastdds::dds::DataReader* get() const { return reader_; }

 protected:
  /// Creates the DDS reader, listened to by this object (the subclass's constructor, last).
  void Open() {
    if (participant_.in_process()) {
      this->JoinLocal(participant_, [this](const void* msg, const ReceiveInfo& ri) {
        const Msg& m = *static_cast<const Msg*>(msg);
        if (this->AcceptLocal(m, validator_)) handler_(m, ri);
      });
      return;
    }
    reader_ = participant_.subscriber()->create_datareader_with_profile(topic_, qos_profile_, this);
    if (reader_ == nullptr) {
      throw DdsError("cannot create reader on '" + topic_->get_name() + "' with QoS profile '" + qos_profile_ + "'");
    }
  }
  /// Deletes the DDS reader (the subclass's destructor, first; again here, a no-op).
  void Close() {
    this->LeaveLocal();
    if (reader_ == nullptr) return;
    reader_->set_listener(nullptr);
    participant_.subscriber()->delete_datareader(reader_);
    reader_ = nullptr;
  }

  /// Validates one taken sample and hands it on (or counts it as bad).
  void Deliver(const Msg& msg, const eprosima::fastdds::dds::SampleInfo& info) {
    if (const std::optional<ReceiveInfo> ri = this->Accept(msg, info, validator_)) handler_(msg, *ri);
  }

 private:
  Participant& participant_;
  eprosima::fastdds::dds::Topic* topic_;
  std::string qos_profile_;
  Handler handler_;
  Validator validator_;
  const std::atomic<uint64_t>* type_failures_;
  eprosima::fastdds::dds::DataReader* reader_ = nullptr;
};
}  // namespace detail

/// A reader for large plain types (CameraImage) that never copies a sample: the listener takes samples as
/// loans (with data-sharing, straight from the writer's shared-memory pool), validates them, hands each to
/// `handler(const Msg&, const ReceiveInfo&)` on the listener thread, and returns the loan. The handler must
/// not keep a reference to the sample after it returns, and should be short (it holds the listener thread).
/// Counters and bad-sample accounting as for Reader.
///
/// Trusted writers only. For a plain type Fast DDS 2.9 lends the received payload buffer itself as the sample
/// (SampleLoanManager::get_loan: no deserialisation, so nothing checks the payload's length): a truncated
/// payload arrives as a sample whose bytes past the truncation are whatever the reader's payload pool held
/// before, typically an earlier valid sample, so the validator passes it (dds_malformed_test shows it). Use
/// TakeReader where the writer is not trusted.
template <class PST>
class LoanReader : public detail::HandlerReader<PST> {
 public:
  using Base = detail::HandlerReader<PST>;
  using typename Base::Handler;
  using typename Base::Msg;
  using typename Base::Validator;

  LoanReader(Participant& participant, const std::string& topic, const std::string& qos_profile, Handler handler,
             Validator validator = nullptr)
      : Base(participant, topic, qos_profile, std::move(handler), std::move(validator)) {
    this->Open();
  }
  /// On a topic of the table (topics.hpp), with its QoS class in the participant's clock mode.
  LoanReader(Participant& participant, const Topic<PST>& topic, Handler handler, Validator validator = nullptr)
      : LoanReader(participant, topic.name, participant.Profile(topic.qos), std::move(handler),
                   std::move(validator)) {}
  ~LoanReader() override { this->Close(); }

 private:
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override {
    for (int round = 0; round < 64; ++round) {
      eprosima::fastdds::dds::LoanableSequence<Msg> data;
      eprosima::fastdds::dds::SampleInfoSeq infos;
      if (reader->take(data, infos) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) break;
      for (eprosima::fastdds::dds::LoanableCollection::size_type i = 0; i < infos.length(); ++i) {
        this->Deliver(data[i], infos[i]);
      }
      reader->return_loan(data, infos);
    }
  }
};

/// The same interface as LoanReader, but each sample is taken with take_next_sample into one buffer the reader
/// owns (allocated once), so the type's deserialiser runs on every payload: a malformed or truncated one is
/// caught by detail::GuardedType, counted (BadSamples) and dropped by Fast DDS, never handed on. Costs one
/// deserialisation copy per sample (for a plain type of fixed-size arrays, a memcpy of the payload). The
/// handler runs on the listener thread with a reference into that buffer, valid until it returns.
template <class PST>
class TakeReader : public detail::HandlerReader<PST> {
 public:
  using Base = detail::HandlerReader<PST>;
  using typename Base::Handler;
  using typename Base::Msg;
  using typename Base::Validator;

  TakeReader(Participant& participant, const std::string& topic, const std::string& qos_profile, Handler handler,
             Validator validator = nullptr)
      : Base(participant, topic, qos_profile, std::move(handler), std::move(validator)),
        buffer_(std::make_unique<Msg>()) {
    this->Open();
  }
  /// On a topic of the table (topics.hpp), with its QoS class in the participant's clock mode.
  TakeReader(Participant& participant, const Topic<PST>& topic, Handler handler, Validator validator = nullptr)
      : TakeReader(participant, topic.name, participant.Profile(topic.qos), std::move(handler),
                   std::move(validator)) {}
  ~TakeReader() override { this->Close(); }

 private:
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override {
    eprosima::fastdds::dds::SampleInfo info;
    for (int taken = 0; taken < 4096; ++taken) {
      // Never throws: the type is a detail::GuardedType, whose failed deserialisations Fast DDS drops.
      if (reader->take_next_sample(buffer_.get(), &info) != eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK) {
        break;
      }
      this->Deliver(*buffer_, info);
    }
  }

  std::unique_ptr<Msg> buffer_;  // listener thread only
};

}  // namespace hfv::dds
