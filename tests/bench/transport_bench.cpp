// Transport benchmark (docs/PERFORMANCE.md; label bench, numbers only, nothing asserted): for every hfv topic, on the
// QoS class it uses (configs/dds/hfv_profiles.xml, lockstep and realtime), publish -> receive latency and throughput
// between two processes over the project's loopback-only participant, against a raw Fast DDS ping-pong with the
// same payload and QoS in the same run.
//
// Two processes (fork): the pinger (parent) and the echoer (child), coordinated by pipes (no DDS), one topic at a
// time with its own endpoints, so that discovery of one row never overlaps the measurement of another.
//   hfv path:  dds::Writer -> dds::Reader (listener copies into the FIFO) -> the echoer's thread pops (PopWait, what
//              a service step does) and writes back with dds::Writer; the pinger pops the pong likewise.
//   raw path:  a plain DataWriter / DataReader on the same participant, the same XML QoS, the generated type
//              without hfv's guard; the echoer writes back from its listener; the pinger waits with
//              wait_for_unread_message() and take_next_sample().
//   image: on its own class (`image`: the sensor class with data-sharing, docs/ARCHITECTURE.md), both paths; then
//              once more without data-sharing (raw path only, on the sensor class: the image over UDP), the ping
//              built in a loaned sample, taken as a loan, the echoer's pong a fresh loan with the ping's header (no
//              pixel copy), so the two image rows compare data-sharing with UDP.
// Latency = round trip / 2 of one sample in flight (p50, p99, max over --samples). CPU per delivered sample (hfv
// path): --samples more exchanges, one sample in flight (each delivery wakes a waiting reader, as a service's step
// waits in the loop), the CPU of both processes (every thread, CLOCK_PROCESS_CPUTIME_ID) over them less that of the
// same wall time idle (the endpoints' periodic events), / (2 x exchanges). Throughput: the pinger writes
// --burst samples back to back on the hfv path, the echoer counts what its listener takes; rate = received /
// (last - first reception time), with the count received (a KEEP_LAST history or best effort may lose samples in
// a burst).
// Usage: transport_bench --domain N [--clock lockstep|realtime|both] [--samples K] [--burst M] [--json FILE]
//        [--topics a,b] (run inside tests/integration/netns_run.sh: the participant is loopback-only anyway).
#include <fastdds/dds/core/LoanableSequence.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "sorted_quantile.hpp"

namespace {

namespace fdds = eprosima::fastdds::dds;
namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
using hfv::dds::QosClass;
using ReturnCode = eprosima::fastrtps::types::ReturnCode_t;
using namespace std::chrono_literals;

constexpr uint64_t kWarmupTick = 1000000000ULL;  // warm-up pings use ticks from here (never a measured tick)
constexpr uint64_t kCpuTick = 2000000000ULL;     // and the CPU block's from here

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

/// CPU time of this process, every thread [ns].
int64_t ProcessCpuNs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<int64_t>(t.tv_sec) * 1000000000LL + t.tv_nsec;
}

// ----------------------------------------------------------------------------------------------- coordination
// One line per command over a pipe: "R <row>", "T" (count, do not echo), "E" (report the count), "U" (report the
// process's CPU time), "D" (row done), "Q" (quit). Replies: "K", "C <received> <span_ns>", or "U <cpu_ns>".
struct Pipe {
  int rd = -1, wr = -1;
  void Send(const std::string& line) const {
    const std::string l = line + "\n";
    if (write(wr, l.data(), l.size()) != static_cast<ssize_t>(l.size())) std::perror("transport_bench: pipe");
  }
  std::string Receive() const {
    std::string line;
    char c = 0;
    while (read(rd, &c, 1) == 1) {
      if (c == '\n') return line;
      line += c;
    }
    return "Q";  // the other side is gone
  }
};

struct Options {
  int domain = 120;
  std::vector<std::string> clocks = {"lockstep", "realtime"};
  int samples = 300;
  int burst = 300;
  std::string json;
  std::vector<std::string> only_topics;
};

// ----------------------------------------------------------------------------------------------- raw endpoints
fdds::DataWriterQos RawWriterQos(hfv::dds::Participant& p, const std::string& profile) {
  fdds::DataWriterQos q;
  if (p.publisher()->get_datawriter_qos_from_profile(profile, q) != ReturnCode::RETCODE_OK) {
    throw hfv::dds::DdsError("no data_writer profile " + profile);
  }
  return q;
}

fdds::DataReaderQos RawReaderQos(hfv::dds::Participant& p, const std::string& profile) {
  fdds::DataReaderQos q;
  if (p.subscriber()->get_datareader_qos_from_profile(profile, q) != ReturnCode::RETCODE_OK) {
    throw hfv::dds::DdsError("no data_reader profile " + profile);
  }
  return q;
}

/// A raw topic of PST's generated type, registered under "bench_raw::<type>" (the participant's own guarded
/// registration of the real type name stays untouched).
template <class PST>
fdds::Topic* RawTopic(hfv::dds::Participant& p, const std::string& name) {
  fdds::TypeSupport ts(new PST());
  const std::string type_name = "bench_raw::" + ts.get_type_name();
  if (p.get()->find_type(type_name).empty() && ts.register_type(p.get(), type_name) != ReturnCode::RETCODE_OK) {
    throw hfv::dds::DdsError("cannot register " + type_name);
  }
  fdds::Topic* t = p.get()->create_topic(name, type_name, fdds::TOPIC_QOS_DEFAULT);
  if (t == nullptr) throw hfv::dds::DdsError("cannot create raw topic " + name);
  return t;
}

/// Raw echo: the listener takes each ping and writes it back (as a fresh loan with the ping's header when
/// `loaned`).
template <class PST>
class RawEcho : public fdds::DataReaderListener {
 public:
  using Msg = typename PST::type;
  RawEcho(hfv::dds::Participant& p, const std::string& base, const std::string& profile, bool loaned)
      : p_(p), loaned_(loaned), scratch_(std::make_unique<Msg>()) {
    ping_ = RawTopic<PST>(p, base + "/ping");
    pong_ = RawTopic<PST>(p, base + "/pong");
    writer_ = p.publisher()->create_datawriter(pong_, RawWriterQos(p, profile));
    reader_ = p.subscriber()->create_datareader(ping_, RawReaderQos(p, profile), this);
    if (writer_ == nullptr || reader_ == nullptr) throw hfv::dds::DdsError("cannot create raw echo on " + base);
  }
  ~RawEcho() override {
    reader_->set_listener(nullptr);
    p_.subscriber()->delete_datareader(reader_);
    p_.publisher()->delete_datawriter(writer_);
    p_.get()->delete_topic(ping_);
    p_.get()->delete_topic(pong_);
  }

 private:
  void on_data_available(fdds::DataReader* reader) override {
    if (!loaned_) {
      fdds::SampleInfo info;
      while (reader->take_next_sample(scratch_.get(), &info) == ReturnCode::RETCODE_OK) {
        if (info.valid_data) writer_->write(scratch_.get());
      }
      return;
    }
    fdds::LoanableSequence<Msg> data;
    fdds::SampleInfoSeq infos;
    while (reader->take(data, infos) == ReturnCode::RETCODE_OK) {
      for (fdds::LoanableCollection::size_type i = 0; i < infos.length(); ++i) {
        if (!infos[i].valid_data) continue;
        void* sample = nullptr;
        if (writer_->loan_sample(sample) != ReturnCode::RETCODE_OK) continue;
        static_cast<Msg*>(sample)->header() = data[i].header();
        writer_->write(sample);
      }
      reader->return_loan(data, infos);
    }
  }

  hfv::dds::Participant& p_;
  bool loaned_;
  std::unique_ptr<Msg> scratch_;
  fdds::Topic* ping_ = nullptr;
  fdds::Topic* pong_ = nullptr;
  fdds::DataWriter* writer_ = nullptr;
  fdds::DataReader* reader_ = nullptr;
};

// ----------------------------------------------------------------------------------------------- echoer rows
class EchoRow {
 public:
  virtual ~EchoRow() = default;
  virtual void StartCounting() = 0;
  virtual void Counted(uint64_t* received, int64_t* span_ns) = 0;
};

template <class PST>
class HfvEcho : public EchoRow {
 public:
  using Msg = typename PST::type;
  HfvEcho(hfv::dds::Participant& p, const std::string& base, const std::string& profile, size_t fifo)
      : reader_(p, base + "/ping", profile, fifo), writer_(p, base + "/pong", profile) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~HfvEcho() override {
    stop_ = true;
    reader_.Interrupt();
    thread_.join();
  }
  void StartCounting() override {
    std::lock_guard<std::mutex> lock(m_);
    counting_ = true;
    received_ = 0;
    first_ns_ = last_ns_ = 0;
    samples_at_start_ = reader_.counters().samples.load();
  }
  void Counted(uint64_t* received, int64_t* span_ns) override {
    // Until nothing has arrived for 500 ms (the burst and any repairs are over).
    for (;;) {
      std::this_thread::sleep_for(100ms);
      std::lock_guard<std::mutex> lock(m_);
      if (received_ > 0 && NowNs() - last_ns_ > 500000000) break;
      if (received_ == 0 && NowNs() - count_start_ns_ > 3000000000LL) break;
    }
    std::lock_guard<std::mutex> lock(m_);
    // Every sample the listener took (the FIFO may have dropped some before the thread popped them); the span
    // from the reception times of the first and last popped.
    *received = reader_.counters().samples.load() - samples_at_start_;
    *span_ns = last_ns_ - first_ns_;
  }
  void MarkCountStart() { count_start_ns_ = NowNs(); }

 private:
  void Loop() {
    auto m = std::make_unique<Msg>();
    hfv::dds::ReceiveInfo info;
    while (!stop_) {
      if (!reader_.PopWait(*m, 50ms, &info)) continue;
      std::unique_lock<std::mutex> lock(m_);
      if (counting_) {
        const int64_t rx =
            std::chrono::duration_cast<std::chrono::nanoseconds>(info.received.time_since_epoch()).count();
        if (received_ == 0) first_ns_ = rx;
        last_ns_ = std::max(last_ns_, rx);
        received_++;
        continue;
      }
      lock.unlock();
      writer_.WriteRaw(*m);
    }
  }

  hfv::dds::Reader<PST> reader_;
  hfv::dds::Writer<PST> writer_;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  bool counting_ = false;
  uint64_t received_ = 0, samples_at_start_ = 0;
  int64_t first_ns_ = 0, last_ns_ = 0;
  std::atomic<int64_t> count_start_ns_{0};
  std::thread thread_;
};

template <class PST>
class BothEcho : public EchoRow {
 public:
  BothEcho(hfv::dds::Participant& p, const std::string& topic, const std::string& profile, bool raw_loaned)
      : raw_(p, "bench_raw/" + topic, profile, raw_loaned) {
    if (!raw_loaned) hfv_ = std::make_unique<HfvEcho<PST>>(p, "bench/" + topic, profile, Fifo());
  }
  void StartCounting() override {
    if (hfv_) {
      hfv_->MarkCountStart();
      hfv_->StartCounting();
    }
  }
  void Counted(uint64_t* received, int64_t* span_ns) override {
    *received = 0;
    *span_ns = 0;
    if (hfv_) hfv_->Counted(received, span_ns);
  }

 private:
  static size_t Fifo() { return sizeof(typename PST::type) > 100000 ? 16 : 4096; }
  RawEcho<PST> raw_;
  std::unique_ptr<HfvEcho<PST>> hfv_;
};

// ----------------------------------------------------------------------------------------------- pinger
struct Stats {
  size_t n = 0, lost = 0;
  double p50_us = 0, p99_us = 0, max_us = 0;
};

Stats Summarise(std::vector<int64_t> v, size_t lost) {
  Stats s;
  s.n = v.size();
  s.lost = lost;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.p50_us = SortedQuantileUs(v, 0.5);
  s.p99_us = SortedQuantileUs(v, 0.99);
  s.max_us = v.back() * 1e-3;
  return s;
}

struct RowResult {
  std::string topic, type, qos, clock;
  size_t payload_bytes = 0;
  bool raw_loaned = false;
  bool matched = false;
  Stats hfv, raw;
  double cpu_per_sample_us = 0;      // hfv path: both processes' CPU per delivered sample, idle cost subtracted
  double raw_cpu_per_sample_us = 0;  // the same on the raw path
  uint64_t burst_sent = 0, burst_received = 0;
  double msgs_per_s = 0, mbyte_per_s = 0;
};

/// Sends pings until `exchange(tick, timeout)` returns true (the path works both ways), up to `patience`.
bool WarmUp(const std::function<bool(uint64_t, std::chrono::milliseconds)>& exchange, std::chrono::seconds patience) {
  const auto until = std::chrono::steady_clock::now() + patience;
  uint64_t tick = kWarmupTick;
  int ok = 0;
  while (std::chrono::steady_clock::now() < until) {
    if (exchange(tick++, 200ms) && ++ok >= 5) return true;
  }
  return false;
}

/// `exchange(i, timeout)` sends ping i and waits for its pong; latency = round trip / 2.
Stats Measure(const std::function<bool(uint64_t, std::chrono::milliseconds)>& exchange, int samples) {
  std::vector<int64_t> half_rtt;
  size_t lost = 0;
  for (int i = 0; i < samples; ++i) {
    const int64_t t0 = NowNs();
    if (exchange(static_cast<uint64_t>(i), 500ms)) {
      half_rtt.push_back((NowNs() - t0) / 2);
    } else {
      lost++;
    }
  }
  return Summarise(std::move(half_rtt), lost);
}

/// The CPU both processes spend per delivered sample: `samples` exchanges (two deliveries each), against the same
/// wall time without any (Fast DDS's periodic events and the pipe's own round trips count on both sides alike).
double CpuPerDelivery(const std::function<bool(uint64_t, std::chrono::milliseconds)>& exchange, const Pipe& pipe,
                      int samples) {
  auto echoer_cpu = [&] {
    pipe.Send("U");
    std::istringstream in(pipe.Receive());
    std::string c;
    int64_t ns = 0;
    in >> c >> ns;
    return ns;
  };
  const int64_t e0 = echoer_cpu(), p0 = ProcessCpuNs(), t0 = NowNs();
  int done = 0;
  for (int i = 0; i < samples; ++i) done += exchange(kCpuTick + static_cast<uint64_t>(i), 500ms) ? 1 : 0;
  const int64_t t1 = NowNs(), p1 = ProcessCpuNs(), e1 = echoer_cpu();
  const int64_t e2 = echoer_cpu(), p2 = ProcessCpuNs();
  std::this_thread::sleep_for(std::chrono::nanoseconds(t1 - t0));
  const int64_t p3 = ProcessCpuNs(), e3 = echoer_cpu();
  if (done == 0) return 0.0;
  const double busy = static_cast<double>((p1 - p0) + (e1 - e0)), idle = static_cast<double>((p3 - p2) + (e3 - e2));
  return (busy - idle) / (2.0 * done) * 1e-3;
}

// The blocks are equal-sized: the merged p50 / p99 are the medians of the block values, the max the max.
Stats Merge(const std::vector<Stats>& v) {
  Stats s;
  std::vector<double> p50, p99;
  for (const Stats& x : v) {
    s.n += x.n;
    s.lost += x.lost;
    if (x.n == 0) continue;
    p50.push_back(x.p50_us);
    p99.push_back(x.p99_us);
    s.max_us = std::max(s.max_us, x.max_us);
  }
  auto median = [](std::vector<double> a) {
    if (a.empty()) return 0.0;
    std::sort(a.begin(), a.end());
    return a[a.size() / 2];
  };
  s.p50_us = median(p50);
  s.p99_us = median(p99);
  return s;
}

template <class PST>
class RawPing {
 public:
  using Msg = typename PST::type;
  RawPing(hfv::dds::Participant& p, const std::string& base, const std::string& profile, bool loaned)
      : p_(p), loaned_(loaned), msg_(std::make_unique<Msg>()), in_(std::make_unique<Msg>()) {
    ping_ = RawTopic<PST>(p, base + "/ping");
    pong_ = RawTopic<PST>(p, base + "/pong");
    writer_ = p.publisher()->create_datawriter(ping_, RawWriterQos(p, profile));
    reader_ = p.subscriber()->create_datareader(pong_, RawReaderQos(p, profile));
    if (writer_ == nullptr || reader_ == nullptr) throw hfv::dds::DdsError("cannot create raw ping on " + base);
  }
  ~RawPing() {
    p_.subscriber()->delete_datareader(reader_);
    p_.publisher()->delete_datawriter(writer_);
    p_.get()->delete_topic(ping_);
    p_.get()->delete_topic(pong_);
  }
  bool Exchange(uint64_t tick, std::chrono::milliseconds timeout) {
    if (loaned_) {
      void* sample = nullptr;
      if (writer_->loan_sample(sample) != ReturnCode::RETCODE_OK) return false;
      hfv::dds::Stamp(*static_cast<Msg*>(sample), tick, NowNs(), "");
      if (!writer_->write(sample)) return false;
    } else {
      hfv::dds::Stamp(*msg_, tick, NowNs(), "");
      if (!writer_->write(msg_.get())) return false;
    }
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const auto left = until - std::chrono::steady_clock::now();
      if (left <= 0s) return false;
      const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
      if (!reader_->wait_for_unread_message(eprosima::fastrtps::Duration_t(static_cast<int32_t>(ns / 1000000000),
                                                                           static_cast<uint32_t>(ns % 1000000000)))) {
        return false;
      }
      if (loaned_) {
        fdds::LoanableSequence<Msg> data;
        fdds::SampleInfoSeq infos;
        bool got = false;
        while (reader_->take(data, infos) == ReturnCode::RETCODE_OK) {
          for (fdds::LoanableCollection::size_type i = 0; i < infos.length(); ++i) {
            if (infos[i].valid_data && data[i].header().tick() == tick) got = true;
          }
          reader_->return_loan(data, infos);
        }
        if (got) return true;
      } else {
        fdds::SampleInfo info;
        bool got = false;
        while (reader_->take_next_sample(in_.get(), &info) == ReturnCode::RETCODE_OK) {
          if (info.valid_data && in_->header().tick() == tick) got = true;
        }
        if (got) return true;
      }
    }
  }

 private:
  hfv::dds::Participant& p_;
  bool loaned_;
  std::unique_ptr<Msg> msg_, in_;
  fdds::Topic* ping_ = nullptr;
  fdds::Topic* pong_ = nullptr;
  fdds::DataWriter* writer_ = nullptr;
  fdds::DataReader* reader_ = nullptr;
};

template <class PST>
class HfvPing {
 public:
  using Msg = typename PST::type;
  HfvPing(hfv::dds::Participant& p, const std::string& base, const std::string& profile, size_t fifo)
      : writer_(p, base + "/ping", profile), reader_(p, base + "/pong", profile, fifo),
        msg_(std::make_unique<Msg>()), in_(std::make_unique<Msg>()) {}
  bool Exchange(uint64_t tick, std::chrono::milliseconds timeout) {
    hfv::dds::Stamp(*msg_, tick, NowNs(), "");
    if (!writer_.Write(*msg_)) return false;
    return reader_.PopUntil(*in_, [&](const Msg& m) { return m.header().tick() == tick; }, timeout);
  }
  uint64_t Burst(int n) {
    uint64_t ok = 0;
    for (int i = 0; i < n; ++i) {
      hfv::dds::Stamp(*msg_, static_cast<uint64_t>(i), NowNs(), "");
      ok += writer_.Write(*msg_) ? 1 : 0;
    }
    return ok;
  }

 private:
  hfv::dds::Writer<PST> writer_;
  hfv::dds::Reader<PST> reader_;
  std::unique_ptr<Msg> msg_, in_;
};

template <class PST>
RowResult PingRow(hfv::dds::Participant& p, const Pipe& pipe, const std::string& topic, const std::string& profile,
                  bool raw_loaned, const Options& o) {
  RowResult r;
  r.type = PST().getName();
  r.payload_bytes = PST().m_typeSize;
  r.raw_loaned = raw_loaned;
  const size_t fifo = sizeof(typename PST::type) > 100000 ? 16 : 4096;
  RawPing<PST> raw(p, "bench_raw/" + topic, profile, raw_loaned);
  std::unique_ptr<HfvPing<PST>> hfv;
  if (!raw_loaned) hfv = std::make_unique<HfvPing<PST>>(p, "bench/" + topic, profile, fifo);
  auto raw_x = [&](uint64_t t, std::chrono::milliseconds to) { return raw.Exchange(t, to); };
  r.matched = WarmUp(raw_x, 20s);
  if (hfv) {
    auto hfv_x = [&](uint64_t t, std::chrono::milliseconds to) { return hfv->Exchange(t, to); };
    r.matched = WarmUp(hfv_x, 20s) && r.matched;
    if (!r.matched) return r;
    // Interleaved in blocks, so that a burst of load from elsewhere on the machine hits both paths alike.
    std::vector<Stats> hs, ws;
    const int block = std::max(1, o.samples / 5);
    for (int done = 0; done < o.samples; done += block) {
      hs.push_back(Measure(hfv_x, block));
      ws.push_back(Measure(raw_x, block));
    }
    r.hfv = Merge(hs);
    r.raw = Merge(ws);
    r.cpu_per_sample_us = CpuPerDelivery(hfv_x, pipe, o.samples);
    r.raw_cpu_per_sample_us = CpuPerDelivery(raw_x, pipe, o.samples);
    pipe.Send("T");
    pipe.Receive();
    r.burst_sent = hfv->Burst(o.burst);
    pipe.Send("E");
    std::istringstream in(pipe.Receive());
    std::string c;
    int64_t span_ns = 0;
    in >> c >> r.burst_received >> span_ns;
    if (r.burst_received > 1 && span_ns > 0) {
      r.msgs_per_s = static_cast<double>(r.burst_received - 1) / (span_ns * 1e-9);
      r.mbyte_per_s = r.msgs_per_s * static_cast<double>(r.payload_bytes) / 1e6;
    }
  } else {
    if (!r.matched) return r;
    r.raw = Measure(raw_x, o.samples);
  }
  return r;
}

// ----------------------------------------------------------------------------------------------- the rows
struct RowSpec {
  const char* topic;
  QosClass qos;
  bool raw_loaned;
  std::function<std::unique_ptr<EchoRow>(hfv::dds::Participant&, const std::string&, const std::string&, bool)> echo;
  std::function<RowResult(hfv::dds::Participant&, const Pipe&, const std::string&, const std::string&, bool,
                          const Options&)>
      ping;
};

template <class PST>
RowSpec Row(const hfv::dds::Topic<PST>& topic, QosClass qos, bool raw_loaned = false) {
  return RowSpec{topic.name, qos, raw_loaned,
                 [](hfv::dds::Participant& p, const std::string& t, const std::string& prof, bool ds) {
                   return std::unique_ptr<EchoRow>(new BothEcho<PST>(p, t, prof, ds));
                 },
                 &PingRow<PST>};
}

// Every topic of common/dds/topics.hpp with its class (PSM1/operating_state is the same type and class as
// hfv/task_state and is left out), then the image over UDP (the sensor class, raw path only).
std::vector<RowSpec> Rows() {
  return {
      Row(topics::kClock, topics::kClock.qos),
      Row(topics::kMeasuredJs, topics::kMeasuredJs.qos),
      Row(topics::kMeasuredCp, topics::kMeasuredCp.qos),
      Row(topics::kRawWrench, topics::kRawWrench.qos),
      Row(topics::kImage, topics::kImage.qos),
      Row(topics::kGroundTruth, topics::kGroundTruth.qos),
      Row(topics::kSimStatus, topics::kSimStatus.qos),
      Row(topics::kFeatures, topics::kFeatures.qos),
      Row(topics::kSpotTargets, topics::kSpotTargets.qos),
      Row(topics::kMeasuredCf, topics::kMeasuredCf.qos),
      Row(topics::kForceTare, topics::kForceTare.qos),
      Row(topics::kServoCp, topics::kServoCp.qos),
      Row(topics::kControlStatus, topics::kControlStatus.qos),
      Row(topics::kServoJp, topics::kServoJp.qos),
      Row(topics::kIkStatus, topics::kIkStatus.qos),
      Row(topics::kDirective, topics::kDirective.qos),
      Row(topics::kTaskState, topics::kTaskState.qos),
      Row(topics::kLandmarkColours, topics::kLandmarkColours.qos),
      Row(topics::kHeartbeat, topics::kHeartbeat.qos),
      Row(topics::kImage, QosClass::kSensor, true),
  };
}

struct Job {
  std::string clock;
  size_t row;
};

std::vector<Job> Jobs(const Options& o, const std::vector<RowSpec>& rows) {
  std::vector<Job> jobs;
  for (const std::string& clock : o.clocks) {
    for (size_t i = 0; i < rows.size(); ++i) {
      if (!o.only_topics.empty() &&
          std::find(o.only_topics.begin(), o.only_topics.end(), rows[i].topic) == o.only_topics.end()) {
        continue;
      }
      jobs.push_back({clock, i});
    }
  }
  return jobs;
}

std::string Slug(const std::string& clock, const RowSpec& r) {
  return clock + "/" + r.topic + (r.raw_loaned ? "/udp" : "");
}

hfv::dds::ParticipantOptions ParticipantFor(int domain, const char* name) {
  hfv::dds::ParticipantOptions po;
  po.domain_id = domain;
  po.name = name;
  return po;
}

int Echoer(const Options& o, const Pipe& pipe) {
  hfv::dds::Participant p(ParticipantFor(o.domain, "transport_bench_echo"));
  const std::vector<RowSpec> rows = Rows();
  const std::vector<Job> jobs = Jobs(o, rows);
  std::unique_ptr<EchoRow> row;
  for (;;) {
    std::istringstream in(pipe.Receive());
    std::string c;
    in >> c;
    if (c == "R") {
      size_t j = 0;
      in >> j;
      const RowSpec& r = rows[jobs[j].row];
      row = r.echo(p, Slug(jobs[j].clock, r), hfv::dds::QosProfileName(jobs[j].clock, r.qos), r.raw_loaned);
      pipe.Send("K");
    } else if (c == "T") {
      if (row) row->StartCounting();
      pipe.Send("K");
    } else if (c == "E") {
      uint64_t n = 0;
      int64_t span = 0;
      if (row) row->Counted(&n, &span);
      pipe.Send("C " + std::to_string(n) + " " + std::to_string(span));
    } else if (c == "U") {
      pipe.Send("U " + std::to_string(ProcessCpuNs()));
    } else if (c == "D") {
      row.reset();
      pipe.Send("K");
    } else {
      return 0;
    }
  }
}

void WriteJson(const std::string& file, const std::vector<RowResult>& results) {
  std::ofstream f(file);
  auto stats = [](const Stats& s) {
    char b[200];
    std::snprintf(b, sizeof b, "{\"n\": %zu, \"lost\": %zu, \"p50_us\": %.2f, \"p99_us\": %.2f, \"max_us\": %.2f}", s.n,
                  s.lost, s.p50_us, s.p99_us, s.max_us);
    return std::string(b);
  };
  f << "[\n";
  for (size_t i = 0; i < results.size(); ++i) {
    const RowResult& r = results[i];
    f << "  {\"clock\": \"" << r.clock << "\", \"topic\": \"" << r.topic << "\", \"type\": \"" << r.type
      << "\", \"qos\": \"" << r.qos << "\", \"payload_bytes\": " << r.payload_bytes
      << ", \"raw_loaned\": " << (r.raw_loaned ? "true" : "false") << ", \"matched\": "
      << (r.matched ? "true" : "false") << ",\n   \"raw\": " << stats(r.raw);
    if (!r.raw_loaned) {
      f << ",\n   \"hfv\": " << stats(r.hfv) << ", \"burst_sent\": " << r.burst_sent
        << ", \"burst_received\": " << r.burst_received << ", \"msgs_per_s\": " << r.msgs_per_s
        << ", \"mbyte_per_s\": " << r.mbyte_per_s << ", \"cpu_per_sample_us\": " << r.cpu_per_sample_us
        << ", \"raw_cpu_per_sample_us\": " << r.raw_cpu_per_sample_us;
    }
    f << "}" << (i + 1 < results.size() ? "," : "") << "\n";
  }
  f << "]\n";
}

int Pinger(const Options& o, const Pipe& pipe, pid_t child) {
  hfv::dds::Participant p(ParticipantFor(o.domain, "transport_bench_ping"));
  const std::vector<RowSpec> rows = Rows();
  const std::vector<Job> jobs = Jobs(o, rows);
  std::vector<RowResult> results;
  std::printf("transport_bench: round trip / 2 over %d samples per path; hfv = dds::Writer/Reader, raw = plain Fast "
              "DDS, same QoS and payload; burst of %d on the hfv path\n",
              o.samples, o.burst);
  std::printf("%-9s %-22s %-8s %8s | %9s %9s %9s | %9s %9s %9s | %6s %6s | %9s %8s %5s | %7s %7s\n", "clock", "topic",
              "qos", "bytes", "hfv_p50", "hfv_p99", "hfv_max", "raw_p50", "raw_p99", "raw_max", "p50x", "p99x", "msg/s",
              "MB/s", "lost", "cpu_us", "raw_cpu");
  for (size_t j = 0; j < jobs.size(); ++j) {
    const RowSpec& spec = rows[jobs[j].row];
    const std::string profile = hfv::dds::QosProfileName(jobs[j].clock, spec.qos);
    pipe.Send("R " + std::to_string(j));
    pipe.Receive();
    RowResult r = spec.ping(p, pipe, Slug(jobs[j].clock, spec), profile, spec.raw_loaned, o);
    r.topic = std::string(spec.topic) + (spec.raw_loaned ? " (sensor QoS: UDP)" : "");
    r.qos = hfv::dds::QosClassName(spec.qos);
    r.clock = jobs[j].clock;
    pipe.Send("D");
    pipe.Receive();
    auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
    if (spec.raw_loaned) {
      std::printf("%-9s %-22s %-8s %8zu | %9s %9s %9s | %9.1f %9.1f %9.1f | %6s %6s | %9s %8s %5zu%s\n",
                  r.clock.c_str(), "ECM/image_raw UDP", r.qos.c_str(), r.payload_bytes, "-", "-", "-", r.raw.p50_us,
                  r.raw.p99_us, r.raw.max_us, "-", "-", "-", "-", r.raw.lost, r.matched ? "" : "  (no match)");
    } else {
      std::printf(
          "%-9s %-22s %-8s %8zu | %9.1f %9.1f %9.1f | %9.1f %9.1f %9.1f | %6.2f %6.2f | %9.0f %8.1f %5zu | %7.1f %7.1f%s\n",
          r.clock.c_str(), spec.topic, r.qos.c_str(), r.payload_bytes, r.hfv.p50_us, r.hfv.p99_us, r.hfv.max_us,
          r.raw.p50_us, r.raw.p99_us, r.raw.max_us, ratio(r.hfv.p50_us, r.raw.p50_us), ratio(r.hfv.p99_us, r.raw.p99_us),
          r.msgs_per_s, r.mbyte_per_s, r.hfv.lost + r.raw.lost, r.cpu_per_sample_us, r.raw_cpu_per_sample_us,
          r.matched ? "" : "  (no match)");
    }
    std::fflush(stdout);
    results.push_back(r);
  }
  pipe.Send("Q");
  int status = 0;
  waitpid(child, &status, 0);
  if (!o.json.empty()) WriteJson(o.json, results);
  bool all = true;
  for (const RowResult& r : results) all = all && r.matched;
  return all ? 0 : 1;
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--domain") {
      o.domain = std::atoi(v.c_str());
    } else if (a == "--clock") {
      o.clocks = v == "both" ? std::vector<std::string>{"lockstep", "realtime"} : std::vector<std::string>{v};
    } else if (a == "--samples") {
      o.samples = std::max(5, std::atoi(v.c_str()));
    } else if (a == "--burst") {
      o.burst = std::max(2, std::atoi(v.c_str()));
    } else if (a == "--json") {
      o.json = v;
    } else if (a == "--topics") {
      o.only_topics = Split(v);
    } else {
      std::fprintf(stderr, "transport_bench: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  int to_child[2], to_parent[2];
  if (pipe(to_child) != 0 || pipe(to_parent) != 0) return 1;
  std::fflush(stdout);
  const pid_t child = fork();
  if (child == 0) {
    close(to_child[1]);
    close(to_parent[0]);
    _exit(Echoer(o, Pipe{to_child[0], to_parent[1]}));
  }
  close(to_child[0]);
  close(to_parent[1]);
  return Pinger(o, Pipe{to_parent[0], to_child[1]}, child);
}
