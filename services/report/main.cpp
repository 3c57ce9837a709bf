// hfv-report RUN_DIR: builds RUN_DIR/report.html with plots from the run's recording, summary and config
// (see report.hpp). Not a DDS service: it reads files only.
// Exit: 0 written, 1 the report could not be built (the reason on stderr), 2 bad usage.
#include <cstdio>
#include <cstring>
#include <string>

#include "report/report.hpp"

namespace {

constexpr const char* kUsage =
    "usage: hfv-report RUN_DIR [--gnuplot PATH]\n"
    "  Builds RUN_DIR/report.html (figures and their CSV data under RUN_DIR/report/) from RUN_DIR/run.mcap,\n"
    "  RUN_DIR/summary.json and RUN_DIR/config.pbtxt, as deploy/demo writes them. Needs gnuplot (deploy/setup).\n"
    "  Plots: per spot the features converging onto the target quartet, the force over time with the contact\n"
    "  phases, the servo error, the joints against their limits, the endoscope's joints and camera pose; the\n"
    "  camera snapshots; the summary table.\n"
    "Exit: 0 written, 1 failed (reason on stderr), 2 bad usage.\n";

}  // namespace

int main(int argc, char** argv) {
  hfv::reporting::Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (a == "--gnuplot" && i + 1 < argc) {
      options.gnuplot = argv[++i];
    } else if (!a.empty() && a[0] != '-' && options.run_dir.empty()) {
      options.run_dir = a;
    } else {
      std::fprintf(stderr, "hfv-report: unexpected argument %s\n%s", a.c_str(), kUsage);
      return 2;
    }
  }
  if (options.run_dir.empty()) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  while (options.run_dir.size() > 1 && options.run_dir.back() == '/') options.run_dir.pop_back();
  try {
    const hfv::reporting::Result r = hfv::reporting::BuildReport(options);
    for (const auto& w : r.warnings) std::fprintf(stderr, "hfv-report: warning: %s\n", w.c_str());
    std::printf("report: %s\n", r.html_path.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hfv-report: %s\n", e.what());
    return 1;
  }
}
