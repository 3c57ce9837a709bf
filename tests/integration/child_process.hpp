// A service process started by an integration test: its own process group, ended (SIGTERM, then SIGKILL)
// when the object goes away, so that a failing test never leaves it behind. Only processes started here are
// ever signalled, by their process group id; and each is SIGKILLed by the kernel if the test process dies first.
#pragma once

#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace hfv::testing {

/// A run folder made empty: anything left at `path` by an earlier run (run folders are named by PID, and PIDs are
/// reused) is removed first, so that no stale journal or log is mistaken for this run's. Returns `path`.
inline std::string FreshDir(const std::string& path) {
  std::error_code ec;
  std::filesystem::remove_all(path, ec);
  std::filesystem::create_directories(path, ec);
  return path;
}

/// The whole content of a file ("" if it cannot be read): logs of the processes a test started.
inline std::string ReadFile(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

/// The count after "`key` " on the first line of `log` that contains `line` (-1 if either is absent), e.g. the
/// sim's exit line "hfv-sim: ECM commands: ... lockstep timeouts N, holds N".
inline long CountInLine(const std::string& log, const std::string& line, const std::string& key) {
  const size_t from = log.find(line);
  if (from == std::string::npos) return -1;
  const size_t end = log.find('\n', from);
  const size_t at = log.find(key + " ", from);
  return at == std::string::npos || at > end ? -1 : std::atol(log.c_str() + at + key.size() + 1);
}

class ChildProcess {
 public:
  ChildProcess() = default;
  explicit ChildProcess(const std::vector<std::string>& argv, const std::string& stderr_file = "") {
    Start(argv, stderr_file);
  }
  ~ChildProcess() { Kill(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  /// fork + execv of argv[0]; stdout and stderr go to `stderr_file` when given (appended), else inherited.
  void Start(const std::vector<std::string>& argv, const std::string& stderr_file = "") {
    Kill();
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      // Killed with the test: a test ended by a signal or a timeout (no destructors run) leaves nothing behind.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (!stderr_file.empty()) {
        if (FILE* f = std::fopen(stderr_file.c_str(), "a")) {
          dup2(fileno(f), 1);
          dup2(fileno(f), 2);
        }
      }
      // The test's own descriptors (its DDS sockets) stay with the test: a daemon started from here (supervisord)
      // would otherwise keep them open after the test ends.
      for (int fd = 3, max = static_cast<int>(sysconf(_SC_OPEN_MAX)); fd < max && fd < 65536; ++fd) close(fd);
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
    if (pid_ > 0) setpgid(pid_, pid_);
    exited_ = false;
  }

  pid_t pid() const { return pid_; }
  bool running() const { return pid_ > 0 && !exited_; }

  /// Sends `sig` to the child's process group.
  void Signal(int sig) const {
    if (running()) kill(-pid_, sig);
  }

  /// Waits up to `timeout` for the child to exit. Returns its exit code, 128 + signal if it was killed, or -1
  /// on timeout (the child keeps running).
  int Wait(std::chrono::milliseconds timeout) {
    if (pid_ <= 0) return -1;
    if (exited_) return code_;
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        exited_ = true;
        code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return code_;
      }
      if (std::chrono::steady_clock::now() >= until) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }

  /// SIGTERM, up to 3 s of grace, then SIGKILL; reaps the child. Returns the exit code (see Wait).
  int Kill() {
    if (pid_ <= 0) return -1;
    if (!exited_) {
      kill(-pid_, SIGTERM);
      if (Wait(std::chrono::milliseconds(3000)) < 0) {
        kill(-pid_, SIGKILL);
        Wait(std::chrono::milliseconds(5000));
      }
    }
    const int code = code_;
    pid_ = -1;
    return code;
  }

 private:
  pid_t pid_ = -1;
  bool exited_ = false;
  int code_ = -1;
};

/// Removes the Fast DDS data-sharing segments (/dev/shm/fast_datasharing_*, the image stream's: docs/FAULTS.md)
/// that processes killed by a test left behind: those written since `since` that no live process maps. Fast DDS
/// unlinks a segment when its owner deletes the endpoint, so only a `kill -9`'d hfv-sim (its image pool, 8 MB)
/// or hfv-camera (its reader's notification) leaves one; `fastdds shm clean` does not know these. Returns how
/// many were removed.
inline int RemoveOrphanDataSharingSegments(std::filesystem::file_time_type since) {
  namespace fs = std::filesystem;
  const std::string dir = "/dev/shm/", prefix = "fast_datasharing_";
  std::vector<std::string> mapped;
  std::error_code ec;
  for (const fs::directory_entry& proc : fs::directory_iterator("/proc", ec)) {
    const std::string pid = proc.path().filename().string();
    if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream maps(proc.path() / "maps");
    for (std::string line; std::getline(maps, line);) {
      const size_t at = line.find(dir + prefix);
      if (at != std::string::npos) mapped.push_back(line.substr(at + dir.size()));
    }
  }
  int removed = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) != 0 || e.last_write_time(ec) < since || ec) continue;
    if (std::find(mapped.begin(), mapped.end(), name) != mapped.end()) continue;
    if (fs::remove(e.path(), ec)) removed++;
  }
  return removed;
}

/// One "--name VALUE" flag of a process test's command line.
struct TestFlag {
  const char* name;
  std::string* value;
  bool required = true;
};

/// Reads the test's own flags (after ::testing::InitGoogleTest took gtest's), plus `--domain N` into *domain.
/// False, with `usage` printed, if a required flag is missing: main() then returns 2.
inline bool ReadTestFlags(int argc, char** argv, int* domain, std::initializer_list<TestFlag> flags,
                          const char* usage) {
  for (int i = 1; i + 1 < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--domain") *domain = std::atoi(argv[i + 1]);
    for (const TestFlag& f : flags) {
      if (a == f.name) *f.value = argv[i + 1];
    }
  }
  for (const TestFlag& f : flags) {
    if (f.required && f.value->empty()) {
      std::fprintf(stderr, "usage: %s\n", usage);
      return false;
    }
  }
  return true;
}

}  // namespace hfv::testing
