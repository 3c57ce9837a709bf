// The report's builder, internal to hfv_report (report.hpp is the API): the run folder's inputs and the order
// of the parts (report.cpp), the figures with their CSV data and gnuplot scripts (plots.cpp), and the page
// (html.cpp). Times on the axes are seconds from the first ground-truth stamp.
#pragma once

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "config/system_config.hpp"
#include "frames/frames.hpp"
#include "hfv/report/summary.pb.h"
#include "report/report.hpp"

namespace hfv::reporting::internal {

/// The name of a task phase (hfv::msg::Phase), "?" past the last one.
const char* PhaseName(uint32_t p);
/// The name of a spot status (hfv::msg::SpotStatus), "?" past the last one.
const char* SpotStatusName(uint32_t s);
/// `s` with &, <, > and " escaped for HTML text and attribute values.
std::string Html(const std::string& s);
/// One number printed with the printf format `f` (e.g. "%.2f").
std::string Fmt(const char* f, double v);
/// Creates the folder `d` unless it exists. Throws ReportError.
void MakeDir(const std::string& d);
bool Exists(const std::string& p);
/// The whole file, "" if it cannot be read.
std::string ReadText(const std::string& p);
/// Runs argv in `cwd` with stdout and stderr to `log`; returns the exit code (127: could not run).
int Run(const std::vector<std::string>& argv, const std::string& cwd, const std::string& log);

/// Which spot a tick belongs to (see the file comment of report.hpp).
class SpotSegments {
 public:
  explicit SpotSegments(const std::vector<TaskRow>& task) {
    int cur = -1;
    for (const auto& t : task) {
      if (t.current_spot >= 0 && t.current_spot != cur) {
        cur = t.current_spot;
        starts_.push_back({t.tick, cur});
        if (std::find(order_.begin(), order_.end(), cur) == order_.end()) order_.push_back(cur);
      }
    }
  }
  int SpotOf(uint64_t tick) const {
    if (starts_.empty()) return -1;
    int spot = starts_.front().second;
    for (const auto& [from, s] : starts_) {
      if (from > tick) break;
      spot = s;
    }
    return spot;
  }
  /// Spots in the order they were first named.
  const std::vector<int>& Spots() const { return order_; }

 private:
  std::vector<std::pair<uint64_t, int>> starts_;
  std::vector<int> order_;
};

/// The figure of a plot without samples (gnuplot refuses a plot whose points are all undefined).
inline constexpr const char* kEmptyPlot =
    "set label 'no samples' at graph 0.5, graph 0.5 center\nplot [0:1][0:1] -1 notitle\n";

/// A stretch of one task phase, in seconds from the report's time origin.
struct PhaseSpan {
  double from_s = 0.0, to_s = 0.0;
  uint32_t phase = 0;
  int spot = -1;
};

/// One figure and the data behind it.
struct Plot {
  std::string name;           ///< file stem: <name>.gp, <name>.svg|png, data/<name>*.csv
  std::string figure;         ///< file name of the figure (under report/)
  std::string title;
  std::string caption;        ///< plain text under the figure ("" for none)
  struct Series {
    std::string csv;          ///< data/<...>.csv
    std::string topic;
    uint64_t rows = 0;        ///< rows written (= messages of the topic in the plot's scope)
    int64_t read_by_gnuplot = -1;
  };
  std::vector<Series> series;
};

/// Builds the report of one run folder into `result` (BuildReport). Build() once.
class Builder {
 public:
  Builder(const Options& options, Result* result)
      : options_(options), result_(result), dir_(options.run_dir + "/report"), data_(dir_ + "/data") {}

  void Build();

 private:
  double T(int64_t stamp_ns) const { return (stamp_ns - t0_ns_) * 1e-9; }

  void Warn(const std::string& w) { result_->warnings.push_back(w); }

  /// summary.json and config.pbtxt of the run folder, each optional (a warning when missing).
  void LoadSummaryAndConfig();
  /// The last task state at or before `tick`, nullptr before the first.
  const TaskRow* TaskAt(uint64_t tick) const;

  // Figures (plots.cpp). Each figure's script is report/<name>.gp, its data report/data/<name>*.csv.

  /// spans_: the task phases over time (consecutive rows of one phase and spot merged).
  void BuildPhaseSpans();
  /// gnuplot objects shading the contact phases: red SERVO (approach, push), green CONTACT_DWELL / STITCH.
  std::string PhaseShading() const;
  /// Writes a CSV with a '#' header (gnuplot skips it) and returns the row count.
  template <class Rows, class F>
  uint64_t WriteCsv(const std::string& name, const std::string& header, const Rows& rows, F&& row) {
    std::ofstream f(data_ + "/" + name);
    if (!f) throw ReportError(data_ + "/" + name + ": cannot write");
    f.precision(10);
    f << "# " << header << "\n";
    uint64_t n = 0;
    for (const auto& r : rows) {
      if (row(f, r)) {
        f << "\n";
        ++n;
      }
    }
    return n;
  }

  /// The script's preamble: terminal, output, CSV format, and gnuplot's own count of each series' records
  /// (into data/<name>.count, one number per series, in order).
  std::string Preamble(const Plot& p, const std::string& terminal) const;

  /// Writes and runs the script of `p`; checks that gnuplot read every row written and drew the figure, then
  /// adds `p` to plots_. Throws ReportError with gnuplot's output.
  void RunGnuplot(Plot& p, const std::string& script);
  /// The features of `spot` (its ticks by `seg`) and its target quartets in the image plane.
  void FeaturePlot(int spot, const SpotSegments& seg);
  /// The true normal force (tick min..max) and the filtered force norm over time, phases shaded.
  void ForcePlot();
  /// The servo and image errors over time.
  void ServoPlot();
  /// The joint positions over time against the config's limits.
  void JointPlot();
  /// The ECM's joints against the config's limits, and the camera's pose in W (position; view axis and
  /// rotation from the first sample) over time; caption: EcmMotion().
  void EcmPlot();
  /// One sentence: the ECM never moved (its held joints and the camera pose), or how far it moved.
  std::string EcmMotion() const;
  /// X_WC of a camera pose sample: X_WE X_EC (X_WE identity without a config).
  frames::Pose CameraInWorld(const CameraPoseRow& r) const;
  /// Writes the recorded camera frames as report/snapshot_tick<N>.png.
  void Snapshots();

  // The page (html.cpp).

  /// What a snapshot shows: start, touchdown on a spot (CONTACT_DWELL), a spot just marked done, or the phase.
  std::string SnapshotLabel(uint64_t tick, bool first) const;

  /// The summary.json paragraph and per-spot table, cells past their bound marked.
  std::string SummaryTable() const;
  /// Writes run_dir/report.html (after every figure); sets result_->html_path.
  void WriteHtml(const SpotSegments& segments);

  Options options_;
  Result* result_;
  std::string dir_, data_;
  Recording rec_;
  report::RunSummary summary_;
  bool have_summary_ = false;
  config::System config_;
  bool have_config_ = false;
  frames::Pose X_WE_ = frames::Pose::Identity();  ///< ecm.x_we of the run's config
  int64_t t0_ns_ = 0;
  double t_end_s_ = 0.0;
  std::vector<PhaseSpan> spans_;
  std::vector<Plot> plots_;
  std::vector<std::string> snapshot_files_;
};

}  // namespace hfv::reporting::internal
