// One log line format for hfv services: wall time (UTC, ms), sim time, level, program, message.
//
//   2026-12-23T21:01:33.123Z sim=12.345 INFO  hfv-supervisor: phase SERVO -> HOLD (spot 0, ...)
//
// sim= is the last sim time the process set with SetLogSimTime (lockstep: the tick's; realtime: the sim
// clock's last tick it saw), "sim=-" before any. Each line is written whole to stdout with one write and
// flushed, so lines of threads never interleave. Messages must not contain a newline (they are cut there).
#pragma once

#include <cstdint>
#include <string>

namespace hfv::service {

enum class LogLevel { kDebug, kInfo, kWarn, kError };

const char* LogLevelName(LogLevel level);

/// The sim time printed in this process's next lines [ns]; negative: unknown ("sim=-").
void SetLogSimTime(int64_t sim_time_ns);

/// The line for the given times (no trailing newline): the format above, pure (for tests).
std::string FormatLogLine(LogLevel level, int64_t wall_unix_ns, int64_t sim_time_ns, const std::string& program,
                          const std::string& message);

/// Writes one line with the current wall time and the process's sim time to stdout (or SetLogFd's file).
void Log(LogLevel level, const std::string& program, const std::string& message);

/// The log lines go to `fd` from now on instead of stdout (hfv-inproc: its services' log file).
void SetLogFd(int fd);

/// printf-style: formats "program: message[\n]" (the services' older form: the program is what precedes the
/// first ": "), then logs it as Log(level, program, message). One line per trailing-newline-separated part.
void Logf(LogLevel level, const char* format, ...) __attribute__((format(printf, 2, 3)));

}  // namespace hfv::service
