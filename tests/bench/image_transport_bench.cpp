// Image publish -> receive latency between two processes over the project's DDS profiles (the image
// transport's benchmark, docs/PERFORMANCE.md). Three paths, each 300 samples at 100 Hz, lockstep.sensor QoS
// (reliable, data-sharing automatic), measured as reception CLOCK_MONOTONIC minus the stamp taken just before
// write():
//   small:  a 48-byte Clock message through Writer::Write / Reader (the transport baseline);
//   loaned: CameraImage (921 600 bytes) built in a loaned sample (Writer::WriteLoaned) and read in place by
//           dds::LoanReader (what hfv-sim and hfv-camera do);
//   copied: CameraImage written from the application's own buffer (Writer::Write) and received into
//           Reader's FIFO (the copying path).
// Prints percentiles and the ratios to the small-message baseline. Numbers only, nothing asserted.
// Usage: image_transport_bench --domain N (run inside tests/integration/netns_run.sh).
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "sorted_quantile.hpp"

namespace {

namespace msg = hfv::msg;
using namespace std::chrono_literals;
constexpr int kSamples = 300;
const char* kSmall = "bench/small";
const char* kLoaned = "bench/image_loaned";
const char* kCopied = "bench/image_copied";

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

hfv::dds::ParticipantOptions Options(int domain, const char* name) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = domain;
  o.clock_mode = "lockstep";
  o.name = name;
  return o;
}

struct Stats {
  double p50_us = 0, p99_us = 0, max_us = 0;
  size_t n = 0;
};

Stats Summarise(std::vector<int64_t> v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.p50_us = SortedQuantileUs(v, 0.5);
  s.p99_us = SortedQuantileUs(v, 0.99);
  s.max_us = v.back() * 1e-3;
  return s;
}

int Receiver(int domain) {
  hfv::dds::Participant p(Options(domain, "bench_receiver"));
  std::mutex m;
  std::vector<int64_t> small, loaned, copied;
  hfv::dds::Reader<msg::ClockPubSubType> small_reader(p, kSmall, p.Profile(hfv::dds::QosClass::kSensor), 1024);
  hfv::dds::Reader<msg::CameraImagePubSubType> copy_reader(p, kCopied, p.Profile(hfv::dds::QosClass::kSensor), 16);
  hfv::dds::LoanReader<msg::CameraImagePubSubType> loan_reader(
      p, kLoaned, p.Profile(hfv::dds::QosClass::kSensor), [&](const msg::CameraImage& img, const hfv::dds::ReceiveInfo&) {
        const int64_t now = NowNs();
        std::lock_guard<std::mutex> lock(m);
        loaned.push_back(now - img.header().stamp_ns());
      });
  const auto until = std::chrono::steady_clock::now() + 60s;
  auto last_sample = std::chrono::steady_clock::now();
  size_t last_total = 0;
  msg::Clock c;
  auto copy_msg = std::make_unique<msg::CameraImage>();
  while (std::chrono::steady_clock::now() < until) {
    if (small_reader.PopWait(c, 1ms)) small.push_back(NowNs() - c.header().stamp_ns());
    // Reader's listener already copied the image into its FIFO at reception: the latency is taken there.
    hfv::dds::ReceiveInfo info;
    while (copy_reader.Pop(*copy_msg, &info)) {
      copied.push_back(std::chrono::duration_cast<std::chrono::nanoseconds>(info.received.time_since_epoch()).count() -
                       copy_msg->header().stamp_ns());
    }
    std::lock_guard<std::mutex> lock(m);
    if (small.size() >= kSamples && loaned.size() >= kSamples && copied.size() >= kSamples) break;
    const size_t total = small.size() + loaned.size() + copied.size();
    if (total != last_total) {
      last_total = total;
      last_sample = std::chrono::steady_clock::now();
    } else if (total > 0 && std::chrono::steady_clock::now() - last_sample > 2s) {
      break;  // the sender is done; what is missing was lost (printed as n)
    }
  }
  std::lock_guard<std::mutex> lock(m);
  const Stats s = Summarise(small), l = Summarise(loaned), k = Summarise(copied);
  std::printf("image_transport_bench: publish -> receive latency, %d samples per path at 100 Hz, lockstep.sensor QoS\n",
              kSamples);
  std::printf("  %-8s %6s %10s %10s %10s %12s\n", "path", "n", "p50_us", "p99_us", "max_us", "p50/small");
  auto row = [&](const char* name, const Stats& x) {
    std::printf("  %-8s %6zu %10.1f %10.1f %10.1f %12.2f\n", name, x.n, x.p50_us, x.p99_us, x.max_us,
                s.p50_us > 0 ? x.p50_us / s.p50_us : 0.0);
  };
  row("small", s);
  row("loaned", l);
  row("copied", k);
  std::fflush(stdout);
  return (s.n > 0 && l.n > 0 && k.n > 0) ? 0 : 1;
}

int Sender(int domain, pid_t receiver) {
  hfv::dds::Participant p(Options(domain, "bench_sender"));
  hfv::dds::Writer<msg::ClockPubSubType> small(p, kSmall, p.Profile(hfv::dds::QosClass::kSensor));
  hfv::dds::Writer<msg::CameraImagePubSubType> loaned(p, kLoaned, p.Profile(hfv::dds::QosClass::kSensor));
  hfv::dds::Writer<msg::CameraImagePubSubType> copied(p, kCopied, p.Profile(hfv::dds::QosClass::kSensor));
  if (!small.WaitForMatched(1, 20s) || !loaned.WaitForMatched(1, 20s) || !copied.WaitForMatched(1, 20s)) {
    std::fprintf(stderr, "image_transport_bench: the receiver did not match\n");
    return 1;
  }
  std::this_thread::sleep_for(500ms);  // the receiver's side of the match
  auto own = std::make_unique<msg::CameraImage>();
  own->width(640);
  own->height(480);
  own->step(1920);
  std::memset(own->data().data(), 128, own->data().size());
  msg::Clock c;
  auto next = std::chrono::steady_clock::now();
  for (int i = 0; i < kSamples; ++i) {
    next += 10ms;
    std::this_thread::sleep_until(next);
    hfv::dds::Stamp(c, static_cast<uint64_t>(i), NowNs(), "");
    small.Write(c);
    auto fallback = std::make_unique<msg::CameraImage>();
    loaned.WriteLoaned(
        [&](msg::CameraImage& img) {
          img.width(640);
          img.height(480);
          img.step(1920);
          img.data()[0] = static_cast<uint8_t>(i);
          hfv::dds::Stamp(img, static_cast<uint64_t>(i), NowNs(), "C");
        },
        *fallback);
    hfv::dds::Stamp(*own, static_cast<uint64_t>(i), NowNs(), "C");
    copied.Write(*own);
  }
  std::printf("image_transport_bench: %llu of %d images went by loan (the rest by copy: loans unavailable)\n",
              static_cast<unsigned long long>(loaned.LoanedWrites()), kSamples);
  int status = 0;
  waitpid(receiver, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 1;
}

}  // namespace

int main(int argc, char** argv) {
  int domain = 90;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::string(argv[i]) == "--domain") domain = std::atoi(argv[i + 1]);
  }
  std::fflush(stdout);
  const pid_t child = fork();
  if (child == 0) _exit(Receiver(domain));
  return Sender(domain, child);
}
