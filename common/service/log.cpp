#include "service/log.hpp"

#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstdarg>
#include <vector>
#include <cinttypes>
#include <cstdio>
#include <mutex>

namespace hfv::service {

namespace {
std::atomic<int64_t> g_sim_time_ns{-1};
std::mutex g_write_mutex;
std::atomic<int> g_log_fd{STDOUT_FILENO};
}  // namespace

const char* LogLevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug: return "DEBUG";
    case LogLevel::kInfo: return "INFO ";
    case LogLevel::kWarn: return "WARN ";
    case LogLevel::kError: return "ERROR";
  }
  return "?    ";
}

void SetLogSimTime(int64_t sim_time_ns) { g_sim_time_ns.store(sim_time_ns, std::memory_order_relaxed); }

std::string FormatLogLine(LogLevel level, int64_t wall_unix_ns, int64_t sim_time_ns, const std::string& program,
                          const std::string& message) {
  const time_t seconds = static_cast<time_t>(wall_unix_ns / 1000000000);
  const int millis = static_cast<int>((wall_unix_ns % 1000000000) / 1000000);
  tm utc{};
  gmtime_r(&seconds, &utc);
  char wall[96];  // room for any int in each field, so that -Wformat-truncation has nothing to say
  std::snprintf(wall, sizeof wall, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1,
                utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, millis);
  char sim[40];
  if (sim_time_ns < 0) {
    std::snprintf(sim, sizeof sim, "sim=-");
  } else {
    std::snprintf(sim, sizeof sim, "sim=%" PRId64 ".%03d", sim_time_ns / 1000000000,
                  static_cast<int>((sim_time_ns % 1000000000) / 1000000));
  }
  const size_t newline = message.find('\n');
  return std::string(wall) + " " + sim + " " + LogLevelName(level) + " " + program + ": " +
         (newline == std::string::npos ? message : message.substr(0, newline));
}

void SetLogFd(int fd) { g_log_fd = fd; }

void Log(LogLevel level, const std::string& program, const std::string& message) {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  const int64_t wall = static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
  const std::string line =
      FormatLogLine(level, wall, g_sim_time_ns.load(std::memory_order_relaxed), program, message) + "\n";
  std::lock_guard<std::mutex> lock(g_write_mutex);
  const int fd = g_log_fd.load();
  if (fd == STDOUT_FILENO) std::fflush(stdout);  // what the process printed before, first
  size_t done = 0;
  while (done < line.size()) {
    const ssize_t n = ::write(fd, line.data() + done, line.size() - done);
    if (n <= 0) break;
    done += static_cast<size_t>(n);
  }
}

void Logf(LogLevel level, const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list copy;
  va_copy(copy, args);
  const int n = std::vsnprintf(nullptr, 0, format, copy);
  va_end(copy);
  std::string text(n > 0 ? static_cast<size_t>(n) : 0, '\0');
  if (n > 0) std::vsnprintf(text.data(), text.size() + 1, format, args);
  va_end(args);
  while (!text.empty() && text.back() == '\n') text.pop_back();
  std::string program = "hfv";
  const size_t colon = text.find(": ");
  if (colon != std::string::npos && colon < 40 && text.find(' ') >= colon) {
    program = text.substr(0, colon);
    text = text.substr(colon + 2);
  }
  size_t start = 0;
  for (;;) {
    const size_t nl = text.find('\n', start);
    Log(level, program, text.substr(start, nl == std::string::npos ? std::string::npos : nl - start));
    if (nl == std::string::npos) break;
    start = nl + 1;
  }
}

}  // namespace hfv::service
