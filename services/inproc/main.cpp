// hfv-inproc: the whole lockstep loop in one process, without DDS: the floor of what the services cost.
//
// Every service of the loop runs its own entry point (entry.hpp: the same code as hfv-<name>, from the same
// config) on a thread of this process, and every participant is an in-process one (service::SetInProcess): the
// services' endpoints meet on the process's bus (dds/local_bus.hpp), which hands each written message to its
// readers without serialising it. The lockstep handshake orders the ticks exactly as between processes, so a
// run's recording is the distributed run's, message for message (tests/integration/inproc_test.sh).
#include <fcntl.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "entry.hpp"
#include "service/log.hpp"
#include "service/service.hpp"

namespace {

namespace fs = std::filesystem;

const hfv::service::ServiceInfo kInfo{
    "hfv-inproc",
    "the lockstep loop (sim, camera, force, controller, ik, supervisor, hfv-ecm when the view law is on, the judge "
    "and the recorder) in one process, without DDS",
    "Service flags:\n"
    "  --out DIR              run folder (required): summary.json, run.mcap, journal/, logs/services.log\n"
    "                         (every service's log lines)\n"
    "  --scenario NAME        the scene's name in the summary (default: default)\n"
    "  --max-sim-time S       the judge gives up after S seconds of sim time (default 600)\n"
    "  --record on|off        record the run into DIR/run.mcap, as deploy/demo does (default on)\n"
    "  --snapshot-ticks LIST  the recorder's image snapshots (default 0,300,900,1500)\n"
    "\n"
    "Each service runs the code of its own process (hfv-<name>), from the same config, on a thread of this one;\n"
    "they exchange the same topics on an in-process bus instead of DDS (no serialisation, no network, no DDS\n"
    "Security: --domain, --rig and --security play no part). Lockstep only. The judge's progress and table, and the\n"
    "recorder's summary, go to stdout; the services' log lines to DIR/logs/services.log.\n"
    "Exit: the judge's (0 every spot met the bar, 3 the run ended without it), 1 a service failed to start.\n",
    /*realtime_loop=*/false,
    {}};

struct Thread {
  std::string name;
  int (*entry)(int, char**);
  std::vector<std::string> args;
  int rc = 0;
  bool ended = false;
};

std::string Flag(const std::vector<std::string>& extra, const std::string& key, const std::string& fallback) {
  for (size_t i = 0; i + 1 < extra.size(); i += 2) {
    if (extra[i] == key) return extra[i + 1];
  }
  return fallback;
}

int Run(const hfv::service::Startup& startup) {
  if (startup.clock_mode != "lockstep") {
    throw std::invalid_argument("--clock " + startup.clock_mode + ": hfv-inproc runs lockstep only");
  }
  const std::vector<std::string>& extra = startup.options.extra;
  const std::string out_flag = Flag(extra, "--out", "");
  if (out_flag.empty()) throw std::invalid_argument("--out DIR is required");
  const std::string record = Flag(extra, "--record", "on");
  if (record != "on" && record != "off") throw std::invalid_argument("--record '" + record + "': expected on or off");
  fs::create_directories(fs::path(out_flag) / "logs");
  const std::string out = fs::canonical(out_flag).string();
  const std::string config = fs::absolute(startup.options.config_path).string();

  std::vector<std::string> common = {"--config", config, "--clock", "lockstep", "--security", "off"};
  if (!startup.options.profiles_file.empty()) {
    common.insert(common.end(), {"--profiles", startup.options.profiles_file});
  }
  std::vector<Thread> threads;
  auto add = [&](const std::string& name, int (*entry)(int, char**), std::vector<std::string> args) {
    Thread t{name, entry, common, 0, false};
    t.args.insert(t.args.end(), args.begin(), args.end());
    threads.push_back(std::move(t));
  };
  // The judge first, as deploy/demo starts it; then the loop in deploy/up's order.
  add("evaluate", hfv::services::EvaluateMain,
      {"--out", out, "--scenario", Flag(extra, "--scenario", "default"), "--max-sim-time",
       Flag(extra, "--max-sim-time", "600")});
  std::vector<std::string> awaited = {"camera", "force", "controller", "ik", "supervisor"};
  if (startup.config.has_ecm_view() && startup.config.ecm_view().enabled()) awaited.push_back("ecm");
  if (record == "on") awaited.push_back("record");
  awaited.push_back("evaluate");
  std::string await;
  for (const auto& a : awaited) await += (await.empty() ? "" : ",") + a;
  add("sim", hfv::services::SimMain, {"--await", await});
  add("camera", hfv::services::CameraMain, {});
  add("force", hfv::services::ForceMain, {});
  add("controller", hfv::services::ControllerMain, {});
  add("ik", hfv::services::IkMain, {});
  add("supervisor", hfv::services::SupervisorMain, {"--journal", out + "/journal"});
  if (startup.config.has_ecm_view() && startup.config.ecm_view().enabled()) add("ecm", hfv::services::EcmMain, {});
  if (record == "on") {
    add("record", hfv::services::RecordMain,
        {"--out", out + "/run.mcap", "--snapshot-ticks", Flag(extra, "--snapshot-ticks", "0,300,900,1500"),
         "--snapshot-events", "touchdown,done"});
  }

  // The services' log lines to DIR/logs/services.log; what they print (the judge's table) to stdout.
  const std::string log_path = out + "/logs/services.log";
  const int log_fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (log_fd < 0) throw std::runtime_error("cannot write " + log_path);
  hfv::service::SetLogFd(log_fd);

  hfv::service::SetInProcess(true);
  std::vector<std::thread> running;
  std::mutex mutex;
  std::condition_variable ended;
  for (Thread& t : threads) {
    running.emplace_back([&t, &mutex, &ended] {
      std::vector<std::string> argv_text = {"hfv-" + t.name};
      argv_text.insert(argv_text.end(), t.args.begin(), t.args.end());
      std::vector<char*> argv;
      for (auto& a : argv_text) argv.push_back(a.data());
      argv.push_back(nullptr);
      const int rc = t.entry(static_cast<int>(argv_text.size()), argv.data());
      {
        std::lock_guard<std::mutex> lock(mutex);
        t.rc = rc;
        t.ended = true;
      }
      ended.notify_all();
    });
  }
  // The run ends with the judge; a service that ends before it failed (a stop request ends them all).
  std::string failed;
  int failed_rc = 0;
  {
    std::unique_lock<std::mutex> lock(mutex);
    ended.wait(lock, [&] {
      for (const Thread& t : threads) {
        if (t.ended && (t.name == "evaluate" || t.rc != 0)) return true;
      }
      return false;
    });
    for (const Thread& t : threads) {
      if (t.ended && t.name != "evaluate" && t.rc != 0 && failed.empty()) {
        failed = t.name;
        failed_rc = t.rc;
      }
    }
  }
  hfv::service::RequestStop();
  for (auto& r : running) r.join();
  hfv::service::SetLogFd(STDOUT_FILENO);
  close(log_fd);
  int rc = threads[0].rc;
  if (!failed.empty()) {
    std::fprintf(stderr, "hfv-inproc: hfv-%s ended with exit code %d (log: %s)\n", failed.c_str(), failed_rc,
                 log_path.c_str());
    rc = 1;
  }
  for (const Thread& t : threads) {
    if (t.rc != 0 && t.name != "evaluate" && t.name != failed) {
      std::fprintf(stderr, "hfv-inproc: hfv-%s ended with exit code %d\n", t.name.c_str(), t.rc);
    }
  }
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo,
                            {"--out", "--scenario", "--max-sim-time", "--record", "--snapshot-ticks"}, Run);
}
