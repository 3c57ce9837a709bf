#include "service/service.hpp"

#include <execinfo.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <sched.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "config/config.hpp"
#include "config/system_config.hpp"
#include "service/heartbeat.hpp"

namespace hfv::service {

namespace {
std::atomic<bool> g_stop{false};

void OnSignal(int) { g_stop.store(true); }

char g_crash_name[64] = "hfv";

void WriteAll(const char* s) {
  size_t n = std::strlen(s);
  while (n > 0) {
    const ssize_t w = write(STDERR_FILENO, s, n);
    if (w <= 0) return;
    s += w;
    n -= static_cast<size_t>(w);
  }
}

// Only async-signal-safe calls (write, backtrace after its first use, raise), no allocation. SA_RESETHAND has
// put the default action back, so the raise is fatal.
void OnFatalSignal(int sig) {
  char number[16];
  int i = static_cast<int>(sizeof(number)) - 1;
  number[i] = '\0';
  int v = sig;
  do {
    number[--i] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v > 0 && i > 0);
  WriteAll("\n");
  WriteAll(g_crash_name);
  WriteAll(": fatal signal ");
  WriteAll(number + i);
  WriteAll(" (");
  WriteAll(sigabbrev_np(sig) != nullptr ? sigabbrev_np(sig) : "?");
  WriteAll("); backtrace:\n");
  void* frames[64];
  const int depth = backtrace(frames, 64);
  backtrace_symbols_fd(frames, depth, STDERR_FILENO);
  raise(sig);  // blocked until the handler returns
}

bool IsExtra(const std::vector<std::string>& extra_flags, const std::string& flag) {
  for (const auto& f : extra_flags) {
    if (f == flag) return true;
  }
  return false;
}
}  // namespace

std::string Usage(const ServiceInfo& info, const std::vector<std::string>& extra_flags) {
  std::ostringstream s;
  s << info.name << ": " << info.summary << "\n\n"
    << "usage: " << info.name << " --config FILE [--domain N] [--clock lockstep|realtime] [--profiles FILE]"
    << " [--name NAME] [--rig ID]\n       [--host-address IP (--peers IP,... | --discovery-server IP:PORT)]"
    << " [--inject-loss PCT] [--rt-priority N]\n       [--security DIR|off] [--identity NAME]";
  for (const auto& f : extra_flags) s << " [" << f << " VALUE]";
  s << "\n\n"
    << "  --config FILE     system config (protobuf text, schema hfv.config.System), e.g. configs/default.pbtxt\n"
    << "  --domain N        DDS domain id (default: the config's dds.domain_id)\n"
    << "  --clock MODE      lockstep or realtime (default: the config's sim.clock_mode)\n"
    << "  --profiles FILE   Fast DDS XML profiles (default: the config's dds.profiles_file; loopback only)\n"
    << "  --name NAME       instance name in discovery and heartbeats (default: " << info.name << ")\n"
    << "  --rig ID          rig id (letters, digits, '_'; default: none): every topic is in DDS partition\n"
    << "                    hfv.rig.ID, so rigs on one domain do not see each other (all must be given it)\n"
    << "  --host-address IP multi-host deployments only (docs/DEPLOYMENT.md): use this host's IPv4 interface\n"
    << "                    instead of loopback; discovery through --peers (unicast initial peers) or\n"
    << "                    --discovery-server (a Fast DDS Discovery Server, `fast-discovery-server -i 0`)\n"
    << "  --inject-loss PCT fault tests: drop PCT % (0..90) of this process's outgoing user DATA messages\n"
    << "                    (Fast DDS test_UDPv4TransportDescriptor on 127.0.0.1; discovery untouched; the\n"
    << "                    count dropped is printed at exit)\n"
    << "  --rt-priority N   realtime clock mode, services on the loop (sim, camera, force, controller, ik): run at\n"
    << "                    SCHED_FIFO priority N (1..99; default " << kDefaultRtPriority << "; 0 = normal priority);\n"
    << "                    the image's path (camera, controller, ik, the sim's render threads) at N + "
    << kImagePathRaise << ".\n"
    << "                    Needs root or CAP_SYS_NICE; without it the service says so and runs normally\n"
    << "  --security DIR    DDS Security (docs/DEPLOYMENT.md): the folder made by deploy/pki (default:\n"
    << "                    $HFV_SECURITY, else runs/live/pki); `off`: unauthenticated, unencrypted DDS\n"
    << "  --identity NAME   whose certificate and permissions in that folder (default: " << info.name << ")\n"
    << "  --help            this text\n"
    << "  --ports           the topics it reads and writes, one per line, and exit\n";
  if (info.ports.declared) s << "\n" << PortsHelp(info.ports);
  if (!info.description.empty()) s << (info.ports.declared ? "" : "\n") << info.description << "\n";
  s << "\nExit codes: 0 clean shutdown (SIGINT/SIGTERM), 1 bad config or failure, 2 bad command line.\n";
  return s.str();
}

ParseResult ParseCommandLine(int argc, const char* const* argv, const ServiceInfo& info,
                             const std::vector<std::string>& extra_flags) {
  ParseResult r;
  auto fail = [&](const std::string& m) {
    r.outcome = ParseOutcome::kError;
    r.message = m + " (see " + info.name + " --help)";
    return r;
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      r.outcome = ParseOutcome::kHelp;
      r.message = Usage(info, extra_flags);
      return r;
    }
    if (a == "--ports") {
      r.outcome = ParseOutcome::kPorts;
      r.message = PortsListing(info.ports);
      return r;
    }
    const bool known = a == "--config" || a == "--domain" || a == "--clock" || a == "--profiles" || a == "--name" ||
                       a == "--rig" || a == "--inject-loss" || a == "--rt-priority" ||
                       a == "--host-address" || a == "--peers" || a == "--discovery-server" || a == "--security" ||
                       a == "--identity" || IsExtra(extra_flags, a);
    if (!known) return fail("unknown argument '" + a + "'");
    if (i + 1 >= argc) return fail("missing value after " + a);
    const std::string v = argv[++i];
    if (a == "--config") {
      r.options.config_path = v;
    } else if (a == "--domain") {
      char* end = nullptr;
      const long d = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || d < 0 || d > 232) return fail("--domain '" + v + "': expected 0..232");
      r.options.domain_id = static_cast<int>(d);
    } else if (a == "--clock") {
      if (v != "lockstep" && v != "realtime") return fail("--clock '" + v + "': expected lockstep or realtime");
      r.options.clock_mode = v;
    } else if (a == "--profiles") {
      r.options.profiles_file = v;
    } else if (a == "--name") {
      r.options.instance_name = v;
    } else if (a == "--rig") {
      if (v.empty() || !dds::IsValidRigId(v)) return fail("--rig '" + v + "': expected letters, digits and '_' only");
      r.options.rig_id = v;
    } else if (a == "--host-address") {
      if (!dds::IsIpv4Address(v)) return fail("--host-address '" + v + "': expected an IPv4 address");
      r.options.host_address = v;
    } else if (a == "--peers") {
      std::stringstream list(v);
      std::string peer;
      while (std::getline(list, peer, ',')) {
        if (!dds::IsIpv4Address(peer)) return fail("--peers: '" + peer + "' is not an IPv4 address");
        r.options.peers.push_back(peer);
      }
    } else if (a == "--discovery-server") {
      std::string ip;
      uint32_t port = 0;
      if (!dds::ParseIpv4Endpoint(v, &ip, &port)) return fail("--discovery-server '" + v + "': expected IP:PORT");
      r.options.discovery_server = v;
    } else if (a == "--security") {
      if (v.empty()) return fail("--security '': expected a folder made by deploy/pki, or off");
      r.options.security = v;
    } else if (a == "--identity") {
      if (v.empty() || v.find_first_of("/ \t") != std::string::npos) {
        return fail("--identity '" + v + "': expected a name such as hfv-sim");
      }
      r.options.identity = v;
    } else if (a == "--inject-loss") {
      char* end = nullptr;
      const double pct = std::strtod(v.c_str(), &end);
      if (end == v.c_str() || *end != '\0' || !(pct >= 0.0 && pct <= 90.0)) {
        return fail("--inject-loss '" + v + "': expected a percentage 0..90");
      }
      r.options.inject_loss_percent = pct;
    } else if (a == "--rt-priority") {
      char* end = nullptr;
      const long prio = std::strtol(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || prio < 0 || prio > 99) {
        return fail("--rt-priority '" + v + "': expected 0..99");
      }
      r.options.rt_priority = static_cast<int>(prio);
    } else {
      r.options.extra.push_back(a);
      r.options.extra.push_back(v);
    }
  }
  if (r.options.config_path.empty()) return fail("--config FILE is required");
  const bool discovery = !r.options.peers.empty() || !r.options.discovery_server.empty();
  if (r.options.host_address.empty() == discovery) {
    return fail(discovery ? "--peers / --discovery-server need --host-address"
                          : "--host-address needs --peers or --discovery-server");
  }
  if (r.options.instance_name.empty()) r.options.instance_name = info.name;
  r.outcome = ParseOutcome::kRun;
  return r;
}

uint64_t ConfigDigest(const hfv::config::System& config) {
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream out(&bytes);
    google::protobuf::io::CodedOutputStream coded(&out);
    coded.SetSerializationDeterministic(true);
    config.SerializeToCodedStream(&coded);
  }
  uint64_t h = 1469598103934665603ull;
  for (const char c : bytes) h = (h ^ static_cast<uint8_t>(c)) * 1099511628211ull;
  return h == 0 ? 1 : h;
}

Startup Resolve(const CommonOptions& options) {
  Startup s;
  s.options = options;
  s.config = hfv::config::LoadSystemConfig(options.config_path);
  s.domain_id = options.domain_id >= 0 ? options.domain_id : static_cast<int>(s.config.dds().domain_id());
  if (!options.clock_mode.empty()) {
    s.clock_mode = options.clock_mode;
  } else {
    s.clock_mode = s.config.sim().clock_mode() == hfv::config::REALTIME ? "realtime" : "lockstep";
  }
  std::string profiles = options.profiles_file.empty() ? s.config.dds().profiles_file() : options.profiles_file;
  if (!profiles.empty() && profiles[0] != '/') {
    // Relative paths in the config are relative to the repository root (HFV_SOURCE_DIR).
    profiles = std::string(HFV_SOURCE_DIR) + "/" + profiles;
  }
  s.profiles_file = profiles;
  // The partition comes from --rig only: the shipped configs name their rig (dds.rig_id "rig0"), and a tool
  // started without a config (hfv-monitor, a test's observer) must see a system started without --rig.
  s.rig_id = options.rig_id;
  s.security_dir = dds::ResolveSecurityDir(options.security);
  s.config_digest = ConfigDigest(s.config);
  return s;
}

namespace {
std::atomic<bool> g_in_process{false};
}  // namespace

void SetInProcess(bool on) { g_in_process = on; }
bool InProcess() { return g_in_process.load(); }

dds::ParticipantOptions ParticipantOptionsFor(const Startup& startup, const std::string& default_name) {
  dds::ParticipantOptions o;
  o.in_process = InProcess();
  o.domain_id = startup.domain_id;
  o.profiles_file = startup.profiles_file;
  o.clock_mode = startup.clock_mode;
  o.name = startup.options.instance_name.empty() ? default_name : startup.options.instance_name;
  o.inject_loss_percent = startup.options.inject_loss_percent;
  o.rig = startup.rig_id;
  o.host_address = startup.options.host_address;
  o.peers = startup.options.peers;
  o.discovery_server = startup.options.discovery_server;
  o.security_dir = startup.security_dir;
  o.identity = startup.options.identity.empty() ? default_name : startup.options.identity;
  o.declared = DeclaredTopicsOf(startup.ports);
  return o;
}

void InstallStopHandlers() {
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

void InstallCrashReporter(const char* name) {
  std::snprintf(g_crash_name, sizeof(g_crash_name), "%s", name);
  // backtrace() loads libgcc on its first call, which allocates: do that here, not in the handler.
  void* warm[1];
  backtrace(warm, 1);
  // Its own stack, so that a stack overflow of the main thread is reported too (other threads have none).
  static char alt_stack[64 * 1024];
  stack_t ss{};
  ss.ss_sp = alt_stack;
  ss.ss_size = sizeof(alt_stack);
  sigaltstack(&ss, nullptr);
  struct sigaction sa {};
  sa.sa_handler = OnFatalSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND | SA_ONSTACK;
  for (const int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT}) sigaction(sig, &sa, nullptr);
}

bool StopRequested() { return g_stop.load(); }
void RequestStop() { g_stop.store(true); }

bool SleepUnlessStopped(std::chrono::milliseconds d) {
  const auto until = std::chrono::steady_clock::now() + d;
  while (std::chrono::steady_clock::now() < until) {
    if (g_stop.load()) return true;
    std::this_thread::sleep_for(std::min(d, std::chrono::milliseconds(5)));
  }
  return g_stop.load();
}

std::string EnterRealtimePriority(const Startup& startup, const ServiceInfo& info) {
  if (!info.realtime_loop || startup.clock_mode != "realtime" || startup.options.rt_priority <= 0) return "";
  sched_param param{};
  param.sched_priority = std::min(startup.options.rt_priority + std::max(0, info.rt_priority_raise),
                                  sched_get_priority_max(SCHED_FIFO));
  if (sched_setscheduler(0, SCHED_FIFO, &param) != 0) {
    return "realtime priority SCHED_FIFO " + std::to_string(param.sched_priority) + " not permitted (" +
           std::strerror(errno) + "): running at normal priority (--rt-priority 0 turns the attempt off)";
  }
  return "running at realtime priority SCHED_FIFO " + std::to_string(param.sched_priority);
}

bool RaiseFifoPriority(pthread_t thread, int raise) {
  int policy = 0;
  sched_param param{};
  if (pthread_getschedparam(thread, &policy, &param) != 0 || policy != SCHED_FIFO) return false;
  param.sched_priority = std::min(param.sched_priority + std::max(0, raise), sched_get_priority_max(SCHED_FIFO));
  return pthread_setschedparam(thread, SCHED_FIFO, &param) == 0;
}

int LeaveThePath(int rt_priority) {
  int policy = 0;
  sched_param param{};
  // glibc keeps a thread's policy and priority once read or set: after the first call, no system call here.
  if (pthread_getschedparam(pthread_self(), &policy, &param) != 0 || policy != SCHED_FIFO) return 0;
  const int below = std::max(rt_priority - 1, sched_get_priority_min(SCHED_FIFO));
  if (param.sched_priority <= below) return 0;
  const int path = param.sched_priority;
  param.sched_priority = below;
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0 ? path : 0;
}

void BackOnThePath(int priority) {
  if (priority <= 0) return;
  sched_param param{};
  param.sched_priority = priority;
  pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
}

int Main(int argc, const char* const* argv, const ServiceInfo& info, const std::vector<std::string>& extra_flags,
         const std::function<int(const Startup&)>& body) {
  const ParseResult parsed = ParseCommandLine(argc, argv, info, extra_flags);
  if (parsed.outcome == ParseOutcome::kHelp || parsed.outcome == ParseOutcome::kPorts) {
    std::cout << parsed.message;
    return 0;
  }
  if (parsed.outcome == ParseOutcome::kError) {
    std::cerr << info.name << ": " << parsed.message << "\n";
    return 2;
  }
  InstallCrashReporter(info.name.c_str());
  try {
    Startup startup = Resolve(parsed.options);
    startup.ports = info.ports;
    ProcessConfigDigest() = startup.config_digest;
    const std::string priority = EnterRealtimePriority(startup, info);
    if (!priority.empty()) std::cerr << info.name << ": " << priority << "\n";
    InstallStopHandlers();
    return body(startup);
  } catch (const hfv::config::ConfigError& e) {
    std::cerr << info.name << ": bad config:\n" << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << info.name << ": " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hfv::service
