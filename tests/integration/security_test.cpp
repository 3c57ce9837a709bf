// DDS Security against the real hfv-sim process (docs/DEPLOYMENT.md §Security, docs/FAULTS.md §Security):
// - a participant built from the same profiles without the security properties discovers none of the secured
//   sim's endpoints, receives none of its samples, and its joint commands never reach the sim (the sim's own
//   command counters, read by an authenticated observer, stay at zero), while the same commands from the
//   hfv-ik identity do arrive;
// - an authenticated read-only identity (the tests', and the operator's) cannot create a writer on
//   PSM1/servo_jp, while it can read it and publish what its permissions name;
// - bad security files stop a service at start with exit 1 and a message naming the file;
// - a secured writer is named by the process id its participant announced (its GUID no longer carries it);
// - the session key cache the services link (services/session_key_cache.cpp, linked into this test too) is what
//   Fast DDS calls to derive the keys of the secured samples it decodes, and they still decode.
// Usage: security_test --domain N --sim PATH --pki DIR --other-pki DIR (ctest passes them; both folders are made
// by deploy/pki in the test fixture, the second with a CA of its own).
#include <gtest/gtest.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/stat.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "dds/endpoint.hpp"
#include "dds/header.hpp"
#include "dds/participant.hpp"
#include "dds/topics.hpp"
#include "service/heartbeat.hpp"
#include "session_key_cache.hpp"

namespace {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;
namespace fdds = eprosima::fastdds::dds;
using hfv::dds::QosClass;
using hfv::testing::ChildProcess;
using hfv::testing::ReadFile;
using namespace std::chrono_literals;

int g_domain = 185;
std::string g_sim, g_pki, g_other_pki;

hfv::dds::ParticipantOptions Options(const std::string& name, const std::string& identity) {
  hfv::dds::ParticipantOptions o;
  o.domain_id = g_domain;
  o.clock_mode = "realtime";
  o.name = name;
  if (!identity.empty()) {
    o.security_dir = g_pki;
    o.identity = identity;
  }
  return o;
}

/// Counts the endpoints of other participants that the participant discovers. (A participant listener is
/// offered DATA_ON_READERS before its readers' own listeners: it hands it on, so that they still get their data.)
class DiscoveryCounter : public fdds::DomainParticipantListener {
 public:
  void on_data_on_readers(fdds::Subscriber* subscriber) override { subscriber->notify_datareaders(); }
  void on_publisher_discovery(fdds::DomainParticipant* p, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    if (info.info.guid().guidPrefix != p->guid().guidPrefix) endpoints++;
  }
  void on_subscriber_discovery(fdds::DomainParticipant* p, eprosima::fastrtps::rtps::ReaderDiscoveryInfo&& info) override {
    if (info.info.guid().guidPrefix != p->guid().guidPrefix) endpoints++;
  }
  std::atomic<int> endpoints{0};
};

uint64_t CommandsSeen(const msg::SimStatus& s) {
  return s.commands_accepted() + s.commands_clamped() + s.commands_rejected_non_finite() +
         s.commands_rejected_out_of_limits() + s.commands_rejected_wrong_size() + s.commands_force_limited() +
         s.commands_stale();
}

std::vector<std::string> SimArgs(const std::string& security) {
  return {g_sim, "--config", "configs/default.pbtxt", "--domain", std::to_string(g_domain), "--clock", "realtime",
          "--security", security};
}

/// Sends the joint state `js` back as the command of its tick, every 10 ms for `duration`.
int SendCommands(hfv::dds::Writer<msg::JointCommandPubSubType>& writer, const msg::JointState& js,
                 std::chrono::milliseconds duration) {
  const auto end = std::chrono::steady_clock::now() + duration;
  int sent = 0;
  while (std::chrono::steady_clock::now() < end) {
    msg::JointCommand c;
    hfv::dds::Stamp(c, js.header().tick(), js.header().stamp_ns());
    for (int i = 0; i < 7; ++i) c.position()[i] = js.position()[i];
    sent += writer.Write(c) ? 1 : 0;
    std::this_thread::sleep_for(10ms);
  }
  return sent;
}

TEST(Security, AnUnauthenticatedParticipantSeesNoTopicAndItsCommandsNeverArrive) {
  const std::string log = "/tmp/hfv_security_test_" + std::to_string(getpid()) + "_sim.log";
  std::remove(log.c_str());
  ChildProcess sim(SimArgs(g_pki), log);

  // The authenticated side: the tests' read-only identity sees the sim (and the counter counts).
  DiscoveryCounter observer_discovered;
  hfv::dds::ParticipantOptions secure = Options("security-observer", "hfv-test");
  secure.listener = &observer_discovered;
  hfv::dds::Participant observer(secure);
  hfv::dds::Reader<msg::SimStatusPubSubType> status(observer, topics::kSimStatus, 1024);
  hfv::dds::Reader<msg::JointStatePubSubType> js(observer, topics::kMeasuredJs);
  msg::JointState home;
  ASSERT_TRUE(js.PopWait(home, 30000ms)) << "the authenticated observer got no joint state; sim log:\n"
                                         << ReadFile(log);

  // The unauthenticated side: the same profiles, no dds.sec.* properties.
  DiscoveryCounter discovered;
  hfv::dds::ParticipantOptions plain = Options("security-intruder", "");
  plain.listener = &discovered;
  hfv::dds::Participant intruder(plain);
  hfv::dds::Reader<msg::SimStatusPubSubType> intruder_status(intruder, topics::kSimStatus);
  hfv::dds::Reader<msg::JointStatePubSubType> intruder_js(intruder, topics::kMeasuredJs);
  hfv::dds::Writer<msg::JointCommandPubSubType> intruder_command(intruder, topics::kServoJp);
  // 4 s of commands: a few participant lease periods (3 s) and many discovery announcements (1 s).
  const int sent = SendCommands(intruder_command, home, 4000ms);

  msg::SimStatus last;
  ASSERT_TRUE(status.PopWait(last, 5000ms)) << "no hfv/sim_status at the authenticated observer";
  while (status.Pop(last)) {
  }
  EXPECT_EQ(discovered.endpoints.load(), 0) << "the unauthenticated participant discovered secured endpoints";
  EXPECT_GE(observer_discovered.endpoints.load(), 7) << "the authenticated observer discovered the sim's endpoints";
  EXPECT_EQ(intruder_command.counters().matched.load(), 0);
  EXPECT_EQ(intruder_status.counters().samples.load(), 0u);
  EXPECT_EQ(intruder_js.counters().samples.load(), 0u);
  EXPECT_EQ(CommandsSeen(last), 0u) << "the sim counted commands from the unauthenticated writer";
  EXPECT_GT(status.counters().samples.load(), 10u) << "the authenticated observer heard the sim all along";
  EXPECT_GT(sent, 100);
  std::printf("[security] unauthenticated: %d commands written, %d endpoints discovered, %llu + %llu samples "
              "received; authenticated observer: %d endpoints discovered, %llu sim statuses\n",
              sent, discovered.endpoints.load(),
              static_cast<unsigned long long>(intruder_status.counters().samples.load()),
              static_cast<unsigned long long>(intruder_js.counters().samples.load()),
              observer_discovered.endpoints.load(),
              static_cast<unsigned long long>(status.counters().samples.load()));

  // The control: the commanding identity's commands do arrive, so a zero above is not a deaf sim.
  hfv::dds::Participant ik(Options("security-ik", "hfv-ik"));
  hfv::dds::Writer<msg::JointCommandPubSubType> command(ik, topics::kServoJp);
  ASSERT_TRUE(command.WaitForMatched(1, 20000ms)) << "the hfv-ik identity's writer never matched the sim";
  bool arrived = false;
  for (int i = 0; i < 50 && !arrived; ++i) {
    msg::JointState now;
    if (!js.Latest(now)) now = home;
    SendCommands(command, now, 100ms);
    while (status.Pop(last)) arrived = arrived || CommandsSeen(last) > 0;
  }
  EXPECT_TRUE(arrived) << "commands of the hfv-ik identity never reached the sim; sim log:\n" << ReadFile(log);
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0) << ReadFile(log);
}

TEST(Security, SessionKeysAreDerivedOncePerSession) {
  const std::string log = "/tmp/hfv_security_test_" + std::to_string(getpid()) + "_keys_sim.log";
  std::remove(log.c_str());
  ChildProcess sim(SimArgs(g_pki), log);
  hfv::dds::Participant observer(Options("security-keys", "hfv-test"));
  hfv::dds::Reader<msg::JointStatePubSubType> js(observer, topics::kMeasuredJs, 4096);
  msg::JointState s;
  ASSERT_TRUE(js.PopWait(s, 30000ms)) << "no joint state from the secured sim; sim log:\n" << ReadFile(log);
  const auto before = hfv::services::SessionKeyCacheCountsNow();
  const uint64_t received_before = js.counters().samples.load();
  std::this_thread::sleep_for(1000ms);  // the sim's 1 kHz joint states, each payload encrypted
  const auto after = hfv::services::SessionKeyCacheCountsNow();
  const uint64_t received = js.counters().samples.load() - received_before;
  const uint64_t derived = after.derivations - before.derivations, computed = after.misses - before.misses;
  std::printf("[security] 1 s of PSM1/measured_js: %llu samples decoded, %llu session keys asked for, %llu computed\n",
              static_cast<unsigned long long>(received), static_cast<unsigned long long>(derived),
              static_cast<unsigned long long>(computed));
  EXPECT_GT(received, 200u) << "the secured samples did not decode";
  EXPECT_GE(derived, received) << "Fast DDS did not ask the cache for the keys of the samples it decoded";
  EXPECT_LE(computed * 8, derived) << "the keys were computed again and again, not taken from the table";
  EXPECT_EQ(after.passed_on, before.passed_on);
  EXPECT_EQ(js.BadSamples(), 0u);
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0) << ReadFile(log);
}

TEST(Security, ASecuredWriterIsNamedByTheProcessItsParticipantAnnounced) {
  // With DDS Security a participant's GUID prefix is derived from its identity and says nothing of its process;
  // the process id it announced with discovery (dds::kPidProperty) names it instead (dds::WriterName), and is
  // forgotten once it leaves.
  const std::string log = "/tmp/hfv_security_test_" + std::to_string(getpid()) + "_names_sim.log";
  std::remove(log.c_str());
  ChildProcess sim(SimArgs(g_pki), log);
  hfv::dds::Participant observer(Options("security-names", "hfv-test"));
  hfv::dds::Reader<msg::JointStatePubSubType> js(observer, topics::kMeasuredJs, 16);
  msg::JointState s;
  hfv::dds::ReceiveInfo info;
  ASSERT_TRUE(js.PopWait(s, 30000ms, &info)) << "no joint state from the secured sim; sim log:\n" << ReadFile(log);
  const std::string name = hfv::dds::WriterName(info.writer_guid);
  std::printf("[security] the secured sim (pid %d) writes PSM1/measured_js as: %s\n", static_cast<int>(sim.pid()),
              name.c_str());
  EXPECT_EQ(hfv::dds::AnnouncedPid(info.writer_guid), static_cast<long>(sim.pid()));
  EXPECT_EQ(name.rfind("pid " + std::to_string(sim.pid()) + ", writer ", 0), 0u) << name;
  sim.Signal(SIGTERM);
  EXPECT_EQ(sim.Wait(10000ms), 0) << ReadFile(log);
  const auto until = std::chrono::steady_clock::now() + 10s;  // the sim's participant leaves (or its lease ends)
  while (hfv::dds::AnnouncedPid(info.writer_guid) != -1 && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(hfv::dds::AnnouncedPid(info.writer_guid), -1) << "the sim's participant was not forgotten";
}

TEST(Security, AnAuthenticatedReadOnlyIdentityCannotPublishServoJp) {
  for (const std::string identity : {"hfv-test", "hfv-monitor", "hfv-operator"}) {
    hfv::dds::Participant p(Options("security-" + identity, identity));
    EXPECT_THROW((hfv::dds::Writer<msg::JointCommandPubSubType>(p, topics::kServoJp)),
                 hfv::dds::DdsError)
        << identity << " created a writer on " << topics::kServoJp;
    EXPECT_THROW((hfv::dds::Writer<msg::CartesianPosePubSubType>(p, topics::kServoCp)),
                 hfv::dds::DdsError)
        << identity;
    EXPECT_THROW((hfv::dds::Writer<msg::DirectivePubSubType>(p, topics::kDirective)),
                 hfv::dds::DdsError)
        << identity;
    // What the identity may do: read the command topic.
    EXPECT_NO_THROW((hfv::dds::Reader<msg::JointCommandPubSubType>(p, topics::kServoJp)))
        << identity;
  }
  // The operator may send the operator's requests, a read-only tool may not.
  hfv::dds::Participant op(Options("security-operator", "hfv-operator"));
  EXPECT_NO_THROW(
      (hfv::dds::Writer<msg::OperatorCommandPubSubType>(op, topics::kOperator)));
  hfv::dds::Participant test(Options("security-tool", "hfv-test"));
  EXPECT_THROW(
      (hfv::dds::Writer<msg::OperatorCommandPubSubType>(test, topics::kOperator)),
      hfv::dds::DdsError);
  // And the owner may publish its own topic.
  hfv::dds::Participant ik(Options("security-ik-owner", "hfv-ik"));
  EXPECT_NO_THROW(
      (hfv::dds::Writer<msg::JointCommandPubSubType>(ik, topics::kServoJp)));
}

/// A copy of the test PKI in a fresh folder, for breaking one file.
std::string PkiCopy(const std::string& name) {
  const std::string dir = hfv::testing::FreshDir("/tmp/hfv_security_test_" + std::to_string(getpid()) + "_" + name);
  for (const auto& e : std::filesystem::directory_iterator(g_pki)) {
    std::filesystem::copy_file(e.path(), dir + "/" + e.path().filename().string());
  }
  return dir;
}

/// Runs hfv-sim with `security` and returns (exit code, its output).
std::pair<int, std::string> RunSim(const std::string& security, const std::string& name) {
  const std::string log = "/tmp/hfv_security_test_" + std::to_string(getpid()) + "_" + name + ".log";
  std::remove(log.c_str());
  ChildProcess sim(SimArgs(security), log);
  const int code = sim.Wait(20000ms);
  return {code, ReadFile(log)};
}

TEST(Security, BadSecurityFilesStopAServiceWithAClearError) {
  {
    const auto [code, out] = RunSim("/nonexistent/pki", "missing");
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find("'/nonexistent/pki' does not exist"), std::string::npos) << out;
  }
  {
    // Permissions as plain XML, not signed.
    const std::string dir = PkiCopy("unsigned");
    std::ofstream(dir + "/hfv-sim.permissions.smime") << "<?xml version=\"1.0\"?><dds><permissions/></dds>\n";
    const auto [code, out] = RunSim(dir, "unsigned");
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find("hfv-sim.permissions.smime' is not S/MIME-signed"), std::string::npos) << out;
  }
  {
    const std::string dir = PkiCopy("missing_permissions");
    std::filesystem::remove(dir + "/hfv-sim.permissions.smime");
    const auto [code, out] = RunSim(dir, "missing_permissions");
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find("hfv-sim.permissions.smime' cannot be read"), std::string::npos) << out;
  }
  {
    const std::string dir = PkiCopy("open_key");
    chmod((dir + "/hfv-sim.key.pem").c_str(), 0644);
    const auto [code, out] = RunSim(dir, "open_key");
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find("has mode 0644"), std::string::npos) << out;
  }
  {
    // Permissions signed by another deployment's CA: well-formed, but not this CA's.
    const std::string dir = PkiCopy("foreign_permissions");
    std::filesystem::copy_file(g_other_pki + "/hfv-sim.permissions.smime", dir + "/hfv-sim.permissions.smime",
                               std::filesystem::copy_options::overwrite_existing);
    const auto [code, out] = RunSim(dir, "foreign_permissions");
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find("with DDS Security identity 'hfv-sim'"), std::string::npos) << out;
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (!hfv::testing::ReadTestFlags(argc, argv, &g_domain,
                                   {{"--sim", &g_sim}, {"--pki", &g_pki}, {"--other-pki", &g_other_pki}},
                                   "security_test --domain N --sim PATH --pki DIR --other-pki DIR")) {
    return 2;
  }
  return RUN_ALL_TESTS();
}
