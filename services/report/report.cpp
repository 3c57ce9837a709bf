#include "report/report.hpp"

#include <google/protobuf/util/json_util.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "enums/wire_enums.hpp"
#include "model/model.hpp"
#include "report/builder.hpp"

namespace hfv::reporting {

namespace internal {

const char* PhaseName(uint32_t p) { return hfv::enums::TaskPhaseName(p); }

const char* SpotStatusName(uint32_t s) { return hfv::enums::SpotStatusName(s); }

std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

void MakeDir(const std::string& d) {
  if (mkdir(d.c_str(), 0755) != 0 && errno != EEXIST) {
    throw ReportError(d + ": cannot create the folder: " + std::strerror(errno));
  }
}

bool Exists(const std::string& p) {
  struct stat st {};
  return stat(p.c_str(), &st) == 0;
}

std::string ReadText(const std::string& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

/// Runs argv in `cwd` with stdout and stderr to `log`; returns the exit code (127: could not run).
int Run(const std::vector<std::string>& argv, const std::string& cwd, const std::string& log) {
  const pid_t pid = fork();
  if (pid < 0) throw ReportError(std::string("fork: ") + std::strerror(errno));
  if (pid == 0) {
    if (chdir(cwd.c_str()) != 0) _exit(126);
    if (FILE* f = std::fopen(log.c_str(), "w")) {
      dup2(fileno(f), 1);
      dup2(fileno(f), 2);
    }
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execvp(args[0], args.data());
    std::fprintf(stderr, "cannot run %s: %s\n", args[0], std::strerror(errno));
    _exit(127);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

void Builder::Build() {
  const std::string mcap_path = options_.run_dir + "/run.mcap";
  if (!Exists(mcap_path)) throw ReportError(mcap_path + ": no recording (deploy/demo --record on writes it)");
  rec_ = ReadRecording(mcap_path);
  if (!rec_.complete) Warn("run.mcap ends early (a crashed recorder?): the report shows what its chunks hold");
  if (rec_.undecodable > 0) Warn(std::to_string(rec_.undecodable) + " messages did not decode and were skipped");
  LoadSummaryAndConfig();
  MakeDir(dir_);
  MakeDir(data_);
  // Time origin: the first ground-truth stamp (sim time 0 in lockstep; CLOCK_MONOTONIC in realtime).
  t0_ns_ = rec_.truth.empty() ? 0 : rec_.truth.front().stamp_ns;
  for (const auto& r : rec_.truth) t0_ns_ = std::min(t0_ns_, r.stamp_ns);
  if (!rec_.truth.empty()) {
    t_end_s_ = 0.0;
    for (const auto& r : rec_.truth) t_end_s_ = std::max(t_end_s_, T(r.stamp_ns));
  }
  BuildPhaseSpans();
  const SpotSegments segments(rec_.task);
  for (int spot : segments.Spots()) FeaturePlot(spot, segments);
  ForcePlot();
  ServoPlot();
  JointPlot();
  EcmPlot();
  Snapshots();
  WriteHtml(segments);
}

void Builder::LoadSummaryAndConfig() {
  const std::string summary_path = options_.run_dir + "/summary.json";
  if (Exists(summary_path)) {
    google::protobuf::util::JsonParseOptions o;
    o.ignore_unknown_fields = true;
    const auto status = google::protobuf::util::JsonStringToMessage(ReadText(summary_path), &summary_, o);
    if (!status.ok()) throw ReportError(summary_path + ": not a hfv.report.RunSummary: " + status.ToString());
    have_summary_ = true;
  } else {
    Warn("no summary.json in the run folder (hfv-evaluate writes it): no summary table");
  }
  const std::string config_path = options_.run_dir + "/config.pbtxt";
  if (Exists(config_path)) {
    try {
      config_ = config::LoadSystemConfig(config_path);
      X_WE_ = model::MakeX_WE(config_);
      have_config_ = true;
    } catch (const config::ConfigError& e) {
      throw ReportError(std::string("the run's config does not load: ") + e.what());
    }
  } else {
    Warn("no config.pbtxt in the run folder: joint limits and f_d are not drawn, the camera pose is in the ECM base");
  }
}

const TaskRow* Builder::TaskAt(uint64_t tick) const {
  const TaskRow* t = nullptr;
  for (const auto& r : rec_.task) {
    if (r.tick > tick) break;
    t = &r;
  }
  return t;
}

}  // namespace internal

Result BuildReport(const Options& options) {
  Result result;
  internal::Builder(options, &result).Build();
  return result;
}

}  // namespace hfv::reporting
