// DDS layer integration test (label `integration`, run inside `unshare -n` by netns_run.sh):
// 1. two processes exchange every wire type and the received sample equals the sent one;
// 2. a participant made by our helper announces only loopback or shared-memory locators;
// 3. every QoS profile delivers; readers made and deleted while samples arrive never see a half-built object.
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <hfv/msg/hfvPubSubTypes.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"

namespace {

using namespace std::chrono_literals;
namespace msg = hfv::msg;
using hfv::dds::Participant;
using hfv::dds::ParticipantOptions;

int g_domain = 11;
std::string g_self;

// ---- random content for every member of every wire type ----
struct Rng {
  std::mt19937_64 gen{12345};
  void Fill(double& x) { x = std::uniform_real_distribution<double>(-1e3, 1e3)(gen); }
  void Fill(int64_t& x) { x = static_cast<int64_t>(gen()); }
  void Fill(uint64_t& x) { x = gen(); }
  void Fill(int32_t& x) { x = static_cast<int32_t>(gen()); }
  void Fill(uint32_t& x) { x = static_cast<uint32_t>(gen()); }
  void Fill(bool& x) { x = (gen() & 1) != 0; }
  void Fill(char& x) { x = static_cast<char>('a' + gen() % 26); }
  void Fill(uint8_t& x) { x = static_cast<uint8_t>(gen()); }
  template <class T, size_t N>
  void Fill(std::array<T, N>& a) {
    for (auto& x : a) Fill(x);
  }
  void Fill(msg::MsgHeader& h) {
    Fill(h.stamp_ns());
    Fill(h.tick());
    Fill(h.seq());
    h.frame_id().fill('\0');
    for (size_t i = 0; i < 5; ++i) Fill(h.frame_id()[i]);
  }
  void Fill(msg::WrenchSample& w) {
    Fill(w.force_n());
    Fill(w.torque_nm());
  }
  void Fill(msg::SpotTarget& s) {
    Fill(s.spot_id()); Fill(s.s_d_px()); Fill(s.depth_m()); Fill(s.normal_C()); Fill(s.position_C_m());
    Fill(s.valid()); Fill(s.visible()); Fill(s.latched()); Fill(s.latched_tick());
  }
  void Fill(msg::Clock& m) { Fill(m.header()); Fill(m.mode()); Fill(m.sim_time_ns()); Fill(m.steps_per_tick()); Fill(m.physics_step_s()); }
  void Fill(msg::JointState& m) { Fill(m.header()); Fill(m.position()); Fill(m.velocity()); Fill(m.effort()); }
  void Fill(msg::JointCommand& m) { Fill(m.header()); Fill(m.position()); Fill(m.hold()); }
  void Fill(msg::CartesianPose& m) { Fill(m.header()); Fill(m.position_m()); Fill(m.orientation_xyzw()); Fill(m.valid()); }
  void Fill(msg::RawWrench& m) {
    Fill(m.header()); Fill(m.first_sample_ns()); Fill(m.sample_period_s()); Fill(m.count()); Fill(m.samples());
  }
  void Fill(msg::FilteredWrench& m) {
    Fill(m.header()); Fill(m.force_n()); Fill(m.torque_nm()); Fill(m.bias_force_n()); Fill(m.health_flags());
    Fill(m.healthy()); Fill(m.in_contact()); Fill(m.samples());
  }
  void Fill(msg::CameraImage& m) {
    Fill(m.header()); Fill(m.width()); Fill(m.height()); Fill(m.step()); Fill(m.encoding()); Fill(m.data());
  }
  void Fill(msg::Features& m) {
    Fill(m.header()); Fill(m.s_px()); Fill(m.depth_m()); Fill(m.depth_source()); Fill(m.valid());
    Fill(m.ordering_confident()); Fill(m.points_found()); Fill(m.residual_px()); Fill(m.quality()); Fill(m.from_oracle());
  }
  void Fill(msg::SpotTargets& m) { Fill(m.header()); Fill(m.count()); Fill(m.spots()); }
  void Fill(msg::ControlStatus& m) {
    Fill(m.header()); Fill(m.mode()); Fill(m.target_spot()); Fill(m.servo_error_px_rms()); Fill(m.image_error_px_rms());
    Fill(m.force_error_n()); Fill(m.force_n()); Fill(m.position_error_m()); Fill(m.rotation_error_rad());
    Fill(m.in_contact()); Fill(m.saturated()); Fill(m.converged()); Fill(m.holding()); Fill(m.hold_reason());
  }
  void Fill(msg::IkStatus& m) {
    Fill(m.header()); Fill(m.converged()); Fill(m.residual_position_m()); Fill(m.residual_rotation_rad());
    Fill(m.iterations()); Fill(m.limited()); Fill(m.holding()); Fill(m.hold_reason());
  }
  void Fill(msg::Directive& m) { Fill(m.header()); Fill(m.mode()); Fill(m.target_spot()); Fill(m.jaw_rad()); }
  void Fill(msg::TaskState& m) {
    Fill(m.header()); Fill(m.phase()); Fill(m.current_spot()); Fill(m.spot_count()); Fill(m.spots());
    Fill(m.attempts()); Fill(m.done_count()); Fill(m.failed_count());
  }
  void Fill(msg::LandmarkColours& m) { Fill(m.header()); Fill(m.spot_count()); Fill(m.spots()); }
  void Fill(msg::GroundTruth& m) {
    Fill(m.header()); Fill(m.X_WT_position_m()); Fill(m.X_WT_orientation_xyzw()); Fill(m.ee_landmarks_C_m());
    Fill(m.ee_landmarks_image_px()); Fill(m.penetration_m()); Fill(m.normal_force_n()); Fill(m.peak_normal_force_n());
    Fill(m.min_normal_force_n()); Fill(m.sample_count()); Fill(m.normal_force_samples_n());
  }
  void Fill(msg::Heartbeat& m) {
    Fill(m.header()); m.service().fill('\0'); m.service()[0] = 's'; Fill(m.pid()); Fill(m.state());
    Fill(m.hold_reason()); Fill(m.ticks()); Fill(m.bad_samples()); Fill(m.deadline_misses()); Fill(m.rejected_commands());
    Fill(m.config_digest());
  }
};

template <class PST>
std::string Name() {
  PST t;
  std::string n = t.getName();
  return n.substr(n.rfind(':') + 1);
}

template <class PST>
const char* ProfileFor() {
  return std::is_same_v<PST, msg::CameraImagePubSubType> ? "lockstep.sensor" : "lockstep.status";
}

// ---- the echo process ----
struct EchoBase {
  virtual ~EchoBase() = default;
  virtual void Pump() = 0;
};
template <class PST>
struct Echo : EchoBase {
  Echo(Participant& p)
      : reader(p, "test/in/" + Name<PST>(), ProfileFor<PST>(), 8), writer(p, "test/out/" + Name<PST>(), ProfileFor<PST>()) {}
  void Pump() override {
    typename PST::type m;
    while (reader.Pop(m)) writer.WriteRaw(m);
  }
  hfv::dds::Reader<PST> reader;
  hfv::dds::Writer<PST> writer;
};

template <class... PST>
std::vector<std::unique_ptr<EchoBase>> MakeEchoes(Participant& p) {
  std::vector<std::unique_ptr<EchoBase>> v;
  (v.push_back(std::make_unique<Echo<PST>>(p)), ...);
  return v;
}

#define HFV_ALL_TOPIC_TYPES                                                                                   \
  msg::ClockPubSubType, msg::JointStatePubSubType, msg::JointCommandPubSubType, msg::CartesianPosePubSubType, \
      msg::RawWrenchPubSubType, msg::FilteredWrenchPubSubType, msg::CameraImagePubSubType,                    \
      msg::FeaturesPubSubType, msg::SpotTargetsPubSubType, msg::ControlStatusPubSubType,                      \
      msg::IkStatusPubSubType, msg::DirectivePubSubType, msg::TaskStatePubSubType,                            \
      msg::LandmarkColoursPubSubType, msg::GroundTruthPubSubType, msg::HeartbeatPubSubType

std::atomic<bool> g_stop{false};

int RunEcho() {
  signal(SIGTERM, [](int) { g_stop = true; });
  ParticipantOptions o;
  o.domain_id = g_domain;
  o.name = "hfv-test-echo";
  Participant p(o);
  auto echoes = MakeEchoes<HFV_ALL_TOPIC_TYPES>(p);
  const auto until = std::chrono::steady_clock::now() + 120s;  // never outlive a broken parent for long
  while (!g_stop && std::chrono::steady_clock::now() < until && getppid() != 1) {
    for (auto& e : echoes) e->Pump();
    std::this_thread::sleep_for(1ms);
  }
  return 0;
}

// ---- the test process ----
class Child {
 public:
  explicit Child(std::vector<std::string> args) {
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(g_self.c_str()));
      for (auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(g_self.c_str(), argv.data());
      _exit(127);
    }
    setpgid(pid_, pid_);
  }
  ~Child() {
    if (pid_ <= 0) return;
    kill(-pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 200; ++i) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(10ms);
    }
    kill(-pid_, SIGKILL);
    waitpid(pid_, &status, 0);
  }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

template <class PST>
void RoundTrip(Participant& p, Rng& rng) {
  SCOPED_TRACE(Name<PST>());
  hfv::dds::Writer<PST> writer(p, "test/in/" + Name<PST>(), ProfileFor<PST>());
  hfv::dds::Reader<PST> reader(p, "test/out/" + Name<PST>(), ProfileFor<PST>(), 8);
  ASSERT_TRUE(writer.WaitForMatched(1, 20s)) << "echo reader not matched";
  ASSERT_TRUE(reader.WaitForMatched(1, 20s)) << "echo writer not matched";
  auto sent = std::make_unique<typename PST::type>();
  rng.Fill(*sent);
  // A writer learns of the echo's reader before that reader may have learnt of the writer, and a VOLATILE
  // reader ignores what was written before it matched: resend the same sample until the echo comes back.
  auto got = std::make_unique<typename PST::type>();
  bool echoed = false;
  for (int attempt = 0; attempt < 100 && !echoed; ++attempt) {
    ASSERT_TRUE(writer.WriteRaw(*sent));
    echoed = reader.PopWait(*got, 200ms);
  }
  ASSERT_TRUE(echoed) << "no echo within 20 s";
  EXPECT_TRUE(*got == *sent) << "received sample differs from the sent one";
  EXPECT_EQ(reader.BadSamples(), 0u);
}

template <class... PST>
void RoundTripAll(Participant& p, Rng& rng) {
  (RoundTrip<PST>(p, rng), ...);
}

TEST(DdsRoundTrip, EveryWireTypeCrossesProcessesUnchanged) {
  Child echo({"--echo", "--domain", std::to_string(g_domain)});
  ASSERT_GT(echo.pid(), 0);
  ParticipantOptions o;
  o.domain_id = g_domain;
  o.name = "hfv-test-roundtrip";
  Participant p(o);
  Rng rng;
  RoundTripAll<HFV_ALL_TOPIC_TYPES>(p, rng);
}

// Collects the locators that other participants announce in discovery.
class Observer : public eprosima::fastdds::dds::DomainParticipantListener {
 public:
  void on_participant_discovery(eprosima::fastdds::dds::DomainParticipant*,
                                eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    if (info.status != eprosima::fastrtps::rtps::ParticipantDiscoveryInfo::DISCOVERED_PARTICIPANT) return;
    if (info.info.m_participantName.to_string() != "hfv-locator-probe") return;
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& l : info.info.metatraffic_locators.unicast) unicast.push_back(l);
    for (const auto& l : info.info.default_locators.unicast) unicast.push_back(l);
    for (const auto& l : info.info.metatraffic_locators.multicast) multicast.push_back(l);
    for (const auto& l : info.info.default_locators.multicast) multicast.push_back(l);
    found = true;
    cv.notify_all();
  }
  std::mutex mutex;
  std::condition_variable cv;
  bool found = false;
  std::vector<eprosima::fastrtps::rtps::Locator_t> unicast, multicast;
};

// True when this process sees no network interface but `lo`: it runs in a private network namespace.
bool InPrivateNetns() {
  const std::string out = [] {
    std::string r;
    FILE* p = popen("ip -o link show | cut -d: -f2 | tr -d ' '", "r");
    if (p == nullptr) return r;
    char buf[256];
    while (fgets(buf, sizeof(buf), p) != nullptr) r += buf;
    pclose(p);
    return r;
  }();
  return out == "lo\n";
}

TEST(DdsParticipant, AnnouncesOnlyLoopbackOrSharedMemoryLocators) {
  using eprosima::fastrtps::rtps::IPLocator;
  // Give the namespace a second, non-loopback interface, so that a participant that binds every interface
  // would announce 10.213.0.1 and fail. Only ever inside our own private namespace.
  bool have_dummy = false;
  if (InPrivateNetns()) {
    have_dummy = std::system("ip link add hfvv0 type veth peer name hfvv1 && ip addr add 10.213.0.1/24 dev hfvv0 "
                             "&& ip link set hfvv0 up && ip link set hfvv1 up") == 0;
  }
  std::cout << "non-loopback interface 10.213.0.1 present: " << (have_dummy ? "yes" : "no (not in a private namespace, or veth unsupported)")
            << "\n";

  Observer observer;
  ParticipantOptions obs_options;
  obs_options.domain_id = g_domain + 2;
  obs_options.name = "hfv-locator-observer";
  obs_options.listener = &observer;
  Participant obs(obs_options);

  ParticipantOptions probe_options;
  probe_options.domain_id = g_domain + 2;
  probe_options.name = "hfv-locator-probe";
  Participant probe(probe_options);
  {
    std::unique_lock<std::mutex> lock(observer.mutex);
    ASSERT_TRUE(observer.cv.wait_for(lock, 20s, [&] { return observer.found; })) << "probe not discovered";
  }
  std::lock_guard<std::mutex> lock(observer.mutex);
  EXPECT_FALSE(observer.unicast.empty());
  EXPECT_TRUE(observer.multicast.empty()) << "multicast locators announced: " << observer.multicast.size();
  for (const auto& l : observer.unicast) {
    std::ostringstream s;
    s << l;
    SCOPED_TRACE(s.str());
    std::cout << "announced locator: " << s.str() << "\n";
    if (l.kind == LOCATOR_KIND_SHM) continue;
    ASSERT_EQ(l.kind, LOCATOR_KIND_UDPv4) << "unexpected locator kind";
    EXPECT_EQ(IPLocator::toIPv4string(l), "127.0.0.1");
  }
  // And the participant's own QoS says the same: no builtin transports, every UDP transport whitelisted to
  // 127.0.0.1 only.
  const auto& transport = probe.get()->get_qos().transport();
  EXPECT_FALSE(transport.use_builtin_transports);
  int udp = 0;
  for (const auto& t : transport.user_transports) {
    if (auto u = std::dynamic_pointer_cast<eprosima::fastdds::rtps::UDPv4TransportDescriptor>(t)) {
      ++udp;
      EXPECT_EQ(u->interfaceWhiteList, std::vector<std::string>{"127.0.0.1"});
    }
  }
  EXPECT_EQ(udp, 1);
  if (have_dummy) {
    EXPECT_EQ(std::system("ip link del hfvv0"), 0);
  }
}

// Two participants on one domain, named <stem>-writer and <stem>-reader.
struct TwoParticipants {
  TwoParticipants(int domain, const std::string& stem)
      : writer(Options(domain, stem + "-writer")), reader(Options(domain, stem + "-reader")) {}
  static ParticipantOptions Options(int domain, const std::string& name) {
    ParticipantOptions o;
    o.domain_id = domain;
    o.name = name;
    return o;
  }
  Participant writer, reader;
};

// Every QoS class of both clock modes matches its own reader and delivers a sample.
TEST(DdsProfiles, EveryQosProfileMatchesAndDelivers) {
  TwoParticipants two(g_domain + 3, "hfv-profile");
  Participant& pw = two.writer;
  Participant& pr = two.reader;
  for (const char* mode : {"lockstep", "realtime"}) {
    for (const char* cls : {"sensor", "command", "state", "status", "image"}) {
      const std::string profile = std::string(mode) + "." + cls;
      SCOPED_TRACE(profile);
      hfv::dds::Writer<msg::JointCommandPubSubType> w(pw, "test/profile/" + profile, profile);
      hfv::dds::Reader<msg::JointCommandPubSubType> r(pr, "test/profile/" + profile, profile, 4);
      ASSERT_TRUE(w.WaitForMatched(1, 20s));
      ASSERT_TRUE(r.WaitForMatched(1, 20s));
      msg::JointCommand sent, got;
      sent.position()[0] = 0.25;
      bool delivered = false;
      for (int i = 0; i < 100 && !delivered; ++i) {
        ASSERT_TRUE(w.Write(sent));
        delivered = r.PopWait(got, 100ms);
      }
      EXPECT_TRUE(delivered);
      EXPECT_EQ(got.position()[0], 0.25);
      EXPECT_EQ(w.counters().incompatible_qos.load(), 0u);
      EXPECT_EQ(r.counters().incompatible_qos.load(), 0u);
    }
  }
}

// A reader whose listener takes the samples (TakeReader, LoanReader) is made and deleted again and again while a
// writer sends images as fast as it can. A new reader matches the known writer at once and may be called with
// data at once: no callback may reach a reader whose members are not built yet or already gone (a restarted
// hfv-camera took an image into its not yet allocated buffer and died of SIGSEGV). Each reader gets images.
template <template <class> class ReaderT>
void MakeAndDeleteReadersWhileImagesArrive(const std::string& topic) {
  TwoParticipants two(g_domain + 5, "hfv-churn");
  Participant& pr = two.reader;
  hfv::dds::Writer<msg::CameraImagePubSubType> w(two.writer, topic, "lockstep.image");
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    auto image = std::make_unique<msg::CameraImage>();
    image->width(640);
    image->height(480);
    image->step(1920);
    image->encoding(msg::ENCODING_RGB8);
    for (uint64_t tick = 1; !stop.load(); ++tick) {
      image->header().tick(tick);
      w.Write(*image);
      std::this_thread::sleep_for(200us);
    }
  });
  constexpr int kReaders = 150;
  int readers_with_images = 0;
  for (int i = 0; i < kReaders; ++i) {
    std::atomic<int> images{0};
    {
      ReaderT<msg::CameraImagePubSubType> r(pr, topic, "lockstep.image",
                                            [&](const msg::CameraImage& m, const hfv::dds::ReceiveInfo&) {
                                              if (m.width() == 640 && m.header().tick() > 0) images++;
                                            });
      for (int k = 0; k < 400 && images.load() < 3; ++k) std::this_thread::sleep_for(5ms);
    }
    // The reader is gone: its handler is not called any more.
    const int after_delete = images.load();
    std::this_thread::sleep_for(2ms);
    EXPECT_EQ(images.load(), after_delete) << "reader " << i << " was called after it was deleted";
    if (after_delete >= 3) readers_with_images++;
  }
  stop.store(true);
  writer.join();
  EXPECT_EQ(readers_with_images, kReaders);
}

// Staleness by arrival (hfv-controller and hfv-ik in realtime judge an input's age with dds::ArrivalAgeNs): a
// sender whose clock is an hour ahead or an hour behind the reader's gets its fresh samples judged fresh, and a
// sample that has waited is judged by how long it waited, whatever its stamp says. The stamps' own "age" (the rule
// before) would call the first sample an hour old and the second an hour in the future.
TEST(DdsReaders, AgeByArrivalIgnoresASkewedSenderClock) {
  TwoParticipants two(g_domain + 1, "hfv-skew");
  const std::string profile = "realtime.sensor";
  hfv::dds::Writer<msg::JointStatePubSubType> w(two.writer, "test/skew", profile);
  hfv::dds::Reader<msg::JointStatePubSubType> r(two.reader, "test/skew", profile, 4);
  ASSERT_TRUE(w.WaitForMatched(1, 20s));
  ASSERT_TRUE(r.WaitForMatched(1, 20s));
  constexpr int64_t kHourNs = 3600'000'000'000;
  constexpr int64_t kStaleNs = 100'000'000;  // 3 ticks of 33 ms, the services' bound
  for (const int64_t skew_ns : {kHourNs, -kHourNs}) {
    SCOPED_TRACE(skew_ns > 0 ? "sender an hour ahead" : "sender an hour behind");
    msg::JointState sent, got;
    const int64_t sender_now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                   std::chrono::steady_clock::now().time_since_epoch()).count() + skew_ns;
    hfv::dds::Stamp(sent, 7, sender_now, "");
    hfv::dds::ReceiveInfo info;
    bool delivered = false;
    for (int i = 0; i < 50 && !delivered; ++i) {
      ASSERT_TRUE(w.Write(sent));
      delivered = r.PopWait(got, 100ms, &info);
    }
    ASSERT_TRUE(delivered);
    const int64_t reader_now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                   std::chrono::steady_clock::now().time_since_epoch()).count();
    const int64_t by_stamp_ns = reader_now - static_cast<int64_t>(got.header().stamp_ns());
    EXPECT_GT(std::llabs(by_stamp_ns), kHourNs / 2) << "the sender's clock is not skewed: no test";
    const int64_t age_ns = hfv::dds::ArrivalAgeNs(info);
    EXPECT_GE(age_ns, 0);
    EXPECT_LT(age_ns, kStaleNs) << "a fresh sample judged stale";
    // Left waiting for 150 ms, the same sample is stale by arrival.
    std::this_thread::sleep_for(150ms);
    EXPECT_GT(hfv::dds::ArrivalAgeNs(info), kStaleNs);
    std::printf("[skew] sender clock %+.0f s: age by stamp %.1f s, by arrival %.3f ms (then %.1f ms after 150 ms)\n",
                skew_ns * 1e-9, by_stamp_ns * 1e-9, age_ns * 1e-6, hfv::dds::ArrivalAgeNs(info) * 1e-6);
  }
}

// One writer per command-path input (dds::Reader::AcceptOneWriter, used by hfv-ik and hfv-controller): the first
// writer's samples pass; a second writer's are dropped and counted, its GUID kept; once the first writer is gone
// (unmatched), the next sample's writer is latched; ReleaseWriter() forgets the latch at once.
TEST(DdsReaders, OneWriterReaderDropsASecondWritersSamples) {
  ParticipantOptions oa = TwoParticipants::Options(g_domain + 1, "hfv-one-writer-a");
  ParticipantOptions ob = TwoParticipants::Options(g_domain + 1, "hfv-one-writer-b");
  ParticipantOptions orr = TwoParticipants::Options(g_domain + 1, "hfv-one-writer-reader");
  Participant pa(oa), pb(ob), pr(orr);
  const std::string profile = "lockstep.command";
  hfv::dds::Reader<msg::DirectivePubSubType> r(pr, "test/one_writer", profile, 64);
  r.AcceptOneWriter();
  auto wa = std::make_unique<hfv::dds::Writer<msg::DirectivePubSubType>>(pa, "test/one_writer", profile);
  hfv::dds::Writer<msg::DirectivePubSubType> wb(pb, "test/one_writer", profile);
  ASSERT_TRUE(r.WaitForMatched(2, 20s));
  ASSERT_TRUE(wa->WaitForMatched(1, 20s));
  ASSERT_TRUE(wb.WaitForMatched(1, 20s));
  msg::Directive d, got;
  d.target_spot(1);
  ASSERT_TRUE(wa->Write(d));
  ASSERT_TRUE(r.PopWait(got, 5000ms));
  EXPECT_EQ(got.target_spot(), 1);
  d.target_spot(2);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(wb.Write(d));
  d.target_spot(3);
  ASSERT_TRUE(wa->Write(d));
  ASSERT_TRUE(r.PopWait(got, 5000ms));
  EXPECT_EQ(got.target_spot(), 3) << "a second writer's sample got through";
  EXPECT_EQ(r.ForeignSamples(), 3u);
  EXPECT_EQ(hfv::dds::GuidPid(r.ForeignWriter()), static_cast<long>(getpid() & 0xffff));
  // The first writer leaves: the second's next sample is latched.
  wa.reset();
  for (int i = 0; i < 100 && r.counters().matched.load() > 1; ++i) std::this_thread::sleep_for(50ms);
  ASSERT_EQ(r.counters().matched.load(), 1);
  d.target_spot(4);
  ASSERT_TRUE(wb.Write(d));
  ASSERT_TRUE(r.PopWait(got, 5000ms));
  EXPECT_EQ(got.target_spot(), 4);
  EXPECT_EQ(r.ForeignSamples(), 3u);
}

TEST(DdsReaders, TakeReadersMadeAndDeletedWhileImagesArrive) {
  MakeAndDeleteReadersWhileImagesArrive<hfv::dds::TakeReader>("test/churn/take");
}

TEST(DdsReaders, LoanReadersMadeAndDeletedWhileImagesArrive) {
  MakeAndDeleteReadersWhileImagesArrive<hfv::dds::LoanReader>("test/churn/loan");
}

// Two participants with loss injection find each other when neither has one of the first four participant ids:
// they learn of each other only from their own initial peers, which must span the profile's range (32), not the
// lossy transport's default (4). Within this process the ids are handed out in order, so the five plain
// participants take 0..4 and the lossy pair 5 and 6.
TEST(DdsParticipant, LossyParticipantsWithHighIdsDiscoverEachOther) {
  std::vector<std::unique_ptr<Participant>> plain;
  for (int i = 0; i < 5; ++i) {
    plain.push_back(std::make_unique<Participant>(TwoParticipants::Options(g_domain + 5, "hfv-plain-" + std::to_string(i))));
  }
  ParticipantOptions lossy_options = TwoParticipants::Options(g_domain + 5, "hfv-lossy-writer");
  lossy_options.inject_loss_percent = 10.0;
  Participant lossy_writer(lossy_options);
  lossy_options.name = "hfv-lossy-reader";
  Participant lossy_reader(lossy_options);
  hfv::dds::Writer<msg::JointCommandPubSubType> w(lossy_writer, "test/lossy", "lockstep.command");
  hfv::dds::Reader<msg::JointCommandPubSubType> r(lossy_reader, "test/lossy", "lockstep.command", 4);
  EXPECT_TRUE(w.WaitForMatched(1, 15s)) << "the lossy writer never matched the lossy reader";
  EXPECT_TRUE(r.WaitForMatched(1, 15s)) << "the lossy reader never matched the lossy writer";
}

TEST(DdsParticipant, MissingProfilesFileIsAClearError) {
  ParticipantOptions o;
  o.domain_id = g_domain + 4;
  o.profiles_file = "/nonexistent/hfv_profiles.xml";
  try {
    Participant p(o);
    FAIL() << "expected DdsError";
  } catch (const hfv::dds::DdsError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/hfv_profiles.xml"), std::string::npos) << e.what();
  }
}

}  // namespace

int main(int argc, char** argv) {
  g_self = "/proc/self/exe";
  char buf[4096];
  ssize_t n = readlink("/proc/self/exe", buf, sizeof(buf) - 1);
  if (n > 0) {
    buf[n] = '\0';
    g_self = buf;
  }
  bool echo = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--echo") == 0) echo = true;
    if (std::strcmp(argv[i], "--domain") == 0 && i + 1 < argc) g_domain = std::atoi(argv[++i]);
  }
  if (echo) return RunEcho();
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
