// What every hfv-<name> process shares: the command line, config loading with clear errors, SIGINT/SIGTERM,
// the DDS participant options derived from config and flags, and the heartbeat.
//
//   hfv-<name> --config FILE [--domain N] [--clock lockstep|realtime] [--profiles FILE] [--name NAME] [--rig ID]
//            [--host-address IP (--peers IP,... | --discovery-server IP:PORT)] [--security DIR|off]
//            [--identity NAME] [--help] [--ports]
//
// --ports prints the service's declared topics, one per line (service/ports.hpp), for deploy/pki.
// Exit codes: 0 clean shutdown (or --help, --ports), 1 bad config or failure at start, 2 bad command line.
#pragma once

#include <pthread.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "dds/participant.hpp"
#include "service/ports.hpp"
#include "hfv/config/system.pb.h"

namespace hfv::service {

/// Static description of a service, printed by --help.
struct ServiceInfo {
  std::string name;         ///< "hfv-sim"
  std::string summary;      ///< one line: what it does
  std::string description;  ///< what it reads and writes (topics, rates, QoS classes), safe output, statuses
  /// On the realtime loop's path (sim, camera, force, controller, ik): in realtime clock mode it runs at
  /// SCHED_FIFO priority --rt-priority (default kDefaultRtPriority) plus rt_priority_raise when the system
  /// allows it.
  bool realtime_loop = false;
  /// The topics it reads and writes (DeclarePorts); printed by --help and --ports, and the only ones its
  /// participant may create endpoints on. Empty (undeclared): not checked, nothing printed.
  Ports ports = {};
  /// A stage of the image's path (camera, controller, ik): its SCHED_FIFO priority is this much above
  /// --rt-priority, so that a frame's path is not queued behind the tick's other samples (hfv-sim's tick writes
  /// and physics, hfv-force). hfv-sim raises its render threads by kImagePathRaise itself.
  int rt_priority_raise = 0;
};

/// What the image path's stages add to --rt-priority (ServiceInfo::rt_priority_raise).
inline constexpr int kImagePathRaise = 1;

/// SCHED_FIFO priority of the realtime loop's services (ServiceInfo::realtime_loop) unless --rt-priority says.
inline constexpr int kDefaultRtPriority = 10;

/// Options common to every service; flags override the config's dds / sim sections.
struct CommonOptions {
  std::string config_path;
  int domain_id = -1;        ///< -1: from config (dds.domain_id)
  std::string clock_mode;    ///< "": from config (sim.clock_mode)
  std::string profiles_file; ///< "": from config (dds.profiles_file), resolved against the repository root
  std::string instance_name; ///< "": the service name
  std::string rig_id;        ///< "": no rig (the default partition); else the rig's DDS partition
  std::string host_address;        ///< multi-host: this host's IPv4 address ("": loopback only)
  std::vector<std::string> peers;  ///< multi-host: initial peers (IPv4 addresses)
  std::string discovery_server;    ///< multi-host: "IP:PORT" of a Fast DDS Discovery Server
  std::string security;  ///< --security: a deploy/pki folder, "off", or "" (dds::ResolveSecurityDir's default)
  std::string identity;  ///< --identity: the DDS Security identity ("": the service's name, e.g. hfv-sim)
  double inject_loss_percent = 0.0;  ///< fault tests: share of this process's outgoing user DATA dropped
  int rt_priority = kDefaultRtPriority;  ///< realtime loop services in realtime mode: SCHED_FIFO priority, 0 = off
  std::vector<std::string> extra;  ///< service-specific "--key value" pairs, in order (validated by the service)
};

enum class ParseOutcome { kRun, kHelp, kPorts, kError };

struct ParseResult {
  ParseOutcome outcome = ParseOutcome::kError;
  CommonOptions options;
  std::string message;  ///< usage text (help), the ports listing (--ports) or the error
};

/// Parses argv. `extra_flags` are service-specific flags that take a value (e.g. "--seed"); they land in
/// options.extra. Unknown flags, missing values and a missing --config are errors.
ParseResult ParseCommandLine(int argc, const char* const* argv, const ServiceInfo& info,
                             const std::vector<std::string>& extra_flags = {});

/// Usage text for --help.
std::string Usage(const ServiceInfo& info, const std::vector<std::string>& extra_flags = {});

/// Everything resolved at start: the validated config and the effective DDS settings.
struct Startup {
  CommonOptions options;
  hfv::config::System config;
  int domain_id = 0;
  std::string clock_mode;     ///< "lockstep" or "realtime"
  std::string profiles_file;  ///< absolute or as given
  std::string rig_id;         ///< "" (no rig) or the rig id given by --rig
  std::string security_dir;   ///< the deploy/pki folder; "": DDS Security off
  uint64_t config_digest = 0; ///< ConfigDigest(config): what this process runs, in its heartbeats
  Ports ports;                ///< ServiceInfo::ports (service::Main sets it)
};

/// A 64-bit FNV-1a digest of the config's deterministic binary serialisation: equal for equal configs, whatever
/// file or overlays they were read from. Never 0.
uint64_t ConfigDigest(const hfv::config::System& config);

/// Loads and validates the config and applies the flags. Throws hfv::config::ConfigError (bad config) or
/// std::invalid_argument (bad flag value).
Startup Resolve(const CommonOptions& options);

/// The participant options of a service: domain, profiles file and clock mode as resolved, and its name in
/// discovery (--name, else `default_name`, e.g. "hfv-sim"), and its DDS Security identity (--identity, else
/// `default_name`).
dds::ParticipantOptions ParticipantOptionsFor(const Startup& startup, const std::string& default_name);

/// In realtime clock mode, for a service on the realtime loop (info.realtime_loop) and rt_priority > 0: puts the
/// calling thread in SCHED_FIFO at that priority, before any DDS participant exists, so that every thread started
/// later (Fast DDS's receive and event threads, the service's own) inherits it. Returns what was done, for the
/// log ("" when nothing was asked); without the permission (root or CAP_SYS_NICE) it says so and the service
/// runs at normal priority.
std::string EnterRealtimePriority(const Startup& startup, const ServiceInfo& info);

/// Puts `thread`, when it runs at a SCHED_FIFO priority, `raise` priorities higher (at most the highest); false
/// when it is not in SCHED_FIFO (normal priority: nothing to raise) or the system refused.
bool RaiseFifoPriority(pthread_t thread, int raise);

/// A stage of the realtime image path (camera, controller, ik) writes the path's output at its raised SCHED_FIFO
/// priority, and does the rest of its step (the status and spot target writes, the heartbeat, the plate height's
/// fit) below the loop, at `rt_priority` - 1 (at least 1): so that this work never holds a core that hfv-sim's
/// physics thread, at `rt_priority`, needs when it wakes for the step that applies the command.
/// LeaveThePath() lowers the calling thread and returns the priority to come back to; 0 when it changed nothing
/// (the thread is not in SCHED_FIFO, e.g. in lockstep, or already that low). BackOnThePath(p) restores p (0: a
/// no-op).
int LeaveThePath(int rt_priority);
void BackOnThePath(int priority);

/// hfv-inproc: every participant made by ParticipantOptionsFor from now on is an in-process one
/// (dds::ParticipantOptions::in_process): the services of this process meet on its bus, without DDS.
void SetInProcess(bool on);
bool InProcess();

/// SIGINT / SIGTERM set a process-wide stop flag (installed once; async-signal-safe).
void InstallStopHandlers();
/// On a fatal signal (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT) writes "<name>: fatal signal N (NAME)" and the
/// faulting thread's backtrace (one frame per line, "object(function+offset) [address]", for addr2line) to
/// stderr, then dies of the same signal, so the exit status and any core dump are as without the handler.
/// (A stack overflow is reported for the main thread only: it alone gets an alternate signal stack.)
/// `name` is copied (at most 63 characters). Main installs it for every service.
void InstallCrashReporter(const char* name);
bool StopRequested();
/// Sets the stop flag from code (tests, fatal errors).
void RequestStop();
/// Sleeps up to `d`, returning early (true) when a stop was requested.
bool SleepUnlessStopped(std::chrono::milliseconds d);

/// Runs a service: parses the command line, resolves the config, installs the stop handlers and calls
/// `body`; prints errors as "<name>: <reason>" on stderr and maps them to the exit codes above.
int Main(int argc, const char* const* argv, const ServiceInfo& info, const std::vector<std::string>& extra_flags,
         const std::function<int(const Startup&)>& body);

}  // namespace hfv::service
