#include "report/report.hpp"

#include <google/protobuf/util/json_util.h>
#include <hfv/msg/hfvPubSubTypes.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "config/system_config.hpp"
#include "dds/decode.hpp"
#include "dds/topics.hpp"
#include "enums/wire_enums.hpp"
#include "hfv/report/summary.pb.h"
#include "mcap/mcap.hpp"

namespace hfv::reporting {

namespace msg = hfv::msg;
namespace topics = hfv::dds::topics;

namespace {

// ---------------------------------------------------------------------------------------------------------
// Decoding

/// Deserialises a recorded CDR payload (encapsulation header included) with the generated type.
template <class PST>
bool Decode(const mcap::Message& m, typename PST::type* out) {
  return hfv::dds::DeserializeBytes<PST>(m.data.data(), m.data.size(), *out);
}

template <class T>
void Stamp(const T& m, uint64_t* tick, int64_t* stamp_ns) {
  *tick = m.header().tick();
  *stamp_ns = m.header().stamp_ns();
}

}  // namespace

Recording ReadRecording(const std::string& mcap_path) {
  Recording rec;
  mcap::ReadOptions options;
  options.allow_truncated = true;
  // Large payloads (images) are decoded into this one buffer.
  auto image = std::make_unique<msg::CameraImage>();
  mcap::ReadSummary summary;
  try {
    summary = mcap::ReadFile(mcap_path, options, [&](const mcap::Message& m, const mcap::Channel& c) {
      const std::string& t = c.topic;
      bool ok = true;
      if (t == topics::kFeatures) {
        msg::Features f;
        if ((ok = Decode<msg::FeaturesPubSubType>(m, &f))) {
          FeatureRow r;
          Stamp(f, &r.tick, &r.stamp_ns);
          std::copy(f.s_px().begin(), f.s_px().end(), r.s_px.begin());
          r.valid = f.valid();
          rec.features.push_back(r);
        }
      } else if (t == topics::kSpotTargets) {
        msg::SpotTargets s;
        if ((ok = Decode<msg::SpotTargetsPubSubType>(m, &s))) {
          TargetsRow r;
          Stamp(s, &r.tick, &r.stamp_ns);
          for (uint32_t j = 0; j < std::min<uint32_t>(s.count(), msg::kMaxSpots); ++j) {
            const msg::SpotTarget& st = s.spots()[j];
            if (st.spot_id() >= 8) continue;
            std::copy(st.s_d_px().begin(), st.s_d_px().end(), r.s_d_px[st.spot_id()].begin());
            r.valid[st.spot_id()] = st.valid();
          }
          rec.targets.push_back(r);
        }
      } else if (t == topics::kGroundTruth) {
        msg::GroundTruth g;
        if ((ok = Decode<msg::GroundTruthPubSubType>(m, &g))) {
          TruthRow r;
          Stamp(g, &r.tick, &r.stamp_ns);
          r.normal_force_n = g.normal_force_n();
          r.min_force_n = g.min_normal_force_n();
          r.peak_force_n = g.peak_normal_force_n();
          rec.truth.push_back(r);
        }
      } else if (t == topics::kMeasuredCf) {
        msg::FilteredWrench w;
        if ((ok = Decode<msg::FilteredWrenchPubSubType>(m, &w))) {
          WrenchRow r;
          Stamp(w, &r.tick, &r.stamp_ns);
          const auto& f = w.force_n();
          r.norm_n = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
          r.fz_n = f[2];
          r.in_contact = w.in_contact();
          rec.wrench.push_back(r);
        }
      } else if (t == topics::kControlStatus) {
        msg::ControlStatus s;
        if ((ok = Decode<msg::ControlStatusPubSubType>(m, &s))) {
          ControlRow r;
          Stamp(s, &r.tick, &r.stamp_ns);
          r.servo_error_px = s.servo_error_px_rms();
          r.image_error_px = s.image_error_px_rms();
          r.mode = s.mode();
          r.target_spot = s.target_spot();
          rec.control.push_back(r);
        }
      } else if (t == topics::kMeasuredJs) {
        msg::JointState js;
        if ((ok = Decode<msg::JointStatePubSubType>(m, &js))) {
          JointRow r;
          Stamp(js, &r.tick, &r.stamp_ns);
          std::copy(js.position().begin(), js.position().end(), r.q.begin());
          rec.joints.push_back(r);
        }
      } else if (t == topics::kTaskState) {
        msg::TaskState s;
        if ((ok = Decode<msg::TaskStatePubSubType>(m, &s))) {
          TaskRow r;
          Stamp(s, &r.tick, &r.stamp_ns);
          r.phase = s.phase();
          r.current_spot = s.current_spot();
          r.spot_count = s.spot_count();
          std::copy(s.spots().begin(), s.spots().end(), r.spots.begin());
          rec.task.push_back(r);
        }
      } else if (t == topics::kImage) {
        if ((ok = Decode<msg::CameraImagePubSubType>(m, image.get()))) {
          const msg::CameraImage& im = *image;
          const int w = static_cast<int>(im.width()), h = static_cast<int>(im.height());
          const size_t step = im.step();
          const int channels = im.encoding() == msg::ENCODING_MONO8 ? 1 : 3;
          ok = w > 0 && h > 0 && step >= static_cast<size_t>(w) * channels &&
               step * static_cast<size_t>(h) <= im.data().size() && im.encoding() <= msg::ENCODING_MONO8;
          if (ok) {
            const cv::Mat view(h, w, channels == 1 ? CV_8UC1 : CV_8UC3, const_cast<uint8_t*>(im.data().data()), step);
            Snapshot s;
            Stamp(im, &s.tick, &s.stamp_ns);
            if (im.encoding() == msg::ENCODING_RGB8) {
              cv::cvtColor(view, s.bgr, cv::COLOR_RGB2BGR);
            } else if (im.encoding() == msg::ENCODING_MONO8) {
              cv::cvtColor(view, s.bgr, cv::COLOR_GRAY2BGR);
            } else {
              s.bgr = view.clone();
            }
            rec.snapshots.push_back(std::move(s));
          }
        }
      }
      if (!ok) ++rec.undecodable;
    });
  } catch (const mcap::McapError& e) {
    throw ReportError(mcap_path + ": " + e.what());
  }
  for (const auto& [id, n] : summary.messages_per_channel) {
    auto c = summary.channels.find(id);
    if (c != summary.channels.end()) rec.messages_per_topic[c->second.topic] += n;
  }
  rec.complete = summary.complete;
  auto by_tick = [](const auto& a, const auto& b) { return a.tick < b.tick; };
  // hfv-record writes in arrival order; a tick order is what the plots and the spot segments need.
  std::stable_sort(rec.task.begin(), rec.task.end(), by_tick);
  return rec;
}

namespace {

// ---------------------------------------------------------------------------------------------------------
// Helpers

using hfv::enums::SpotStatusName;
using hfv::enums::TaskPhaseName;

std::string Html(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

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
constexpr const char* kEmptyPlot =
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
  struct Series {
    std::string csv;          ///< data/<...>.csv
    std::string topic;
    uint64_t rows = 0;        ///< rows written (= messages of the topic in the plot's scope)
    int64_t read_by_gnuplot = -1;
  };
  std::vector<Series> series;
};

class Builder {
 public:
  Builder(const Options& options, Result* result)
      : options_(options), result_(result), dir_(options.run_dir + "/report"), data_(dir_ + "/data") {}

  void Build() {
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
    Snapshots();
    WriteHtml(segments);
  }

 private:
  double T(int64_t stamp_ns) const { return (stamp_ns - t0_ns_) * 1e-9; }

  void Warn(const std::string& w) { result_->warnings.push_back(w); }

  void LoadSummaryAndConfig() {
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
        have_config_ = true;
      } catch (const config::ConfigError& e) {
        throw ReportError(std::string("the run's config does not load: ") + e.what());
      }
    } else {
      Warn("no config.pbtxt in the run folder: joint limits and f_d are not drawn");
    }
  }

  void BuildPhaseSpans() {
    for (size_t i = 0; i < rec_.task.size(); ++i) {
      const TaskRow& r = rec_.task[i];
      const double from = std::max(0.0, T(r.stamp_ns));
      const double to = i + 1 < rec_.task.size() ? T(rec_.task[i + 1].stamp_ns) : std::max(from, t_end_s_);
      if (!spans_.empty() && spans_.back().phase == r.phase && spans_.back().spot == r.current_spot) {
        spans_.back().to_s = to;
      } else {
        spans_.push_back({from, to, r.phase, r.current_spot});
      }
    }
  }

  /// gnuplot objects shading the contact phases: red SERVO (approach, push), green CONTACT_DWELL / STITCH.
  std::string PhaseShading() const {
    std::ostringstream o;
    int n = 1;
    for (const auto& s : spans_) {
      const char* colour = nullptr;
      if (s.phase == 3) colour = "#f6c3c3";                    // SERVO
      if (s.phase == 4 || s.phase == 5) colour = "#c3ecc3";    // CONTACT_DWELL, STITCH
      if (colour == nullptr || s.to_s <= s.from_s) continue;
      o << "set object " << n++ << " rect from " << s.from_s << ", graph 0 to " << s.to_s
        << ", graph 1 behind fillcolor rgb '" << colour << "' fillstyle solid 1.0 noborder\n";
      if (s.phase == 3 && s.spot >= 0) {
        o << "set label " << n << " 'spot " << s.spot << "' at " << s.from_s << ", graph 0.97 left font ',8'\n";
      }
    }
    return o.str();
  }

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
  std::string Preamble(const Plot& p, const std::string& terminal) const {
    std::ostringstream o;
    o << "# hfv-report: " << p.title << "\n" << terminal << "\nset output '" << p.figure << "'\n"
      << "set datafile separator ','\nset datafile commentschars '#'\nset grid lc rgb '#dddddd'\n"
      << "set print 'data/" << p.name << ".count'\n";
    for (const auto& s : p.series) {
      if (s.rows == 0) {
        o << "print 0\n";
      } else {
        o << "stats '" << s.csv << "' using 1 nooutput\nprint STATS_records\n";
      }
    }
    o << "unset print\n";
    return o.str();
  }

  void RunGnuplot(Plot& p, const std::string& script) {
    const std::string gp = dir_ + "/" + p.name + ".gp";
    std::ofstream(gp) << script;
    const int rc = Run({options_.gnuplot, p.name + ".gp"}, dir_, dir_ + "/" + p.name + ".log");
    if (rc != 0) {
      throw ReportError("gnuplot failed (exit " + std::to_string(rc) + ") on " + gp + ": " +
                        ReadText(dir_ + "/" + p.name + ".log"));
    }
    std::ifstream counts(data_ + "/" + p.name + ".count");
    for (auto& s : p.series) {
      if (!(counts >> s.read_by_gnuplot)) throw ReportError(data_ + "/" + p.name + ".count: missing counts");
      if (s.read_by_gnuplot != static_cast<int64_t>(s.rows)) {
        throw ReportError("gnuplot read " + std::to_string(s.read_by_gnuplot) + " records of " + s.csv + ", " +
                          std::to_string(s.rows) + " were written");
      }
    }
    if (!Exists(dir_ + "/" + p.figure)) throw ReportError("gnuplot wrote no " + dir_ + "/" + p.figure);
    plots_.push_back(p);
  }

  void FeaturePlot(int spot, const SpotSegments& seg) {
    Plot p;
    p.name = "features_spot" + std::to_string(spot);
    p.figure = p.name + ".svg";
    p.title = "Spot " + std::to_string(spot) + ": end-effector features converging onto the target quartet";
    const std::string fcsv = "data/" + p.name + ".csv", tcsv = "data/targets_spot" + std::to_string(spot) + ".csv";
    const auto feature_row = [&](std::ostream& o, const FeatureRow& r) {
      if (seg.SpotOf(r.tick) != spot) return false;
      const TaskRow* task = TaskAt(r.tick);
      const uint32_t phase = task != nullptr ? task->phase : 0;
      // 1 while going to the spot and on it (SELECT, SERVO, CONTACT_DWELL, STITCH), 0 home and retract
      const bool approach = phase >= 2 && phase <= 5;
      o << r.tick << ',' << T(r.stamp_ns);
      for (double v : r.s_px) o << ',' << v;
      o << ',' << (r.valid ? 1 : 0) << ',' << phase << ',' << (approach ? 1 : 0);
      return true;
    };
    const uint64_t nf = WriteCsv(p.name + ".csv",
                                 "tick,t_s,u1,v1,u2,v2,u3,v3,u4,v4 (px from the principal point),valid,phase,approach",
                                 rec_.features, feature_row);
    std::array<double, 8> last_sd{};
    bool have_sd = false;
    const auto target_row = [&](std::ostream& o, const TargetsRow& r) {
      if (seg.SpotOf(r.tick) != spot) return false;
      const bool valid = spot < 8 && r.valid[spot];
      o << r.tick << ',' << T(r.stamp_ns);
      for (int k = 0; k < 8; ++k) o << ',' << (valid ? r.s_d_px[spot][k] : 0.0);
      o << ',' << (valid ? 1 : 0);
      if (valid) {
        last_sd = r.s_d_px[spot];
        have_sd = true;
      }
      return true;
    };
    const uint64_t nt = WriteCsv("targets_spot" + std::to_string(spot) + ".csv",
                                 "tick,t_s,u1,v1,u2,v2,u3,v3,u4,v4,valid: s_d of this spot", rec_.targets, target_row);
    p.series = {{fcsv, topics::kFeatures, nf, -1}, {tcsv, topics::kSpotTargets, nt, -1}};
    std::ostringstream o;
    o << Preamble(p, "set terminal svg size 560,470 enhanced font 'sans,11' background rgb 'white'");
    o << "set title 'Spot " << spot << ": features s (lines) onto s_d (crosses)'\n"
      << "set xlabel 'u [px]'\nset ylabel 'v [px] (down)'\nset yrange [*:*] reverse\nset size ratio -1\n"
      << "set key outside below horizontal font ',9'\n";
    if (have_sd) {
      o << "$final << EOD\n";
      for (int k = 0; k < 4; ++k) o << last_sd[2 * k] << ',' << last_sd[2 * k + 1] << ',' << k + 1 << "\n";
      o << "EOD\n";
    }
    std::vector<std::string> parts;
    if (nf > 0) {
      parts.push_back("for [k=0:3] '" + fcsv +
                      "' using (column(11) > 0 && column(13) == 0 ? column(3+2*k) : 1/0):"
                      "(column(11) > 0 && column(13) == 0 ? column(4+2*k) : 1/0) "
                      "with lines lw 1 dt 3 lc rgb '#b0b0b0' title (k == 0 ? 'home, retract' : '')");
      parts.push_back("for [k=0:3] '" + fcsv +
                      "' using (column(11) > 0 && column(13) > 0 ? column(3+2*k) : 1/0):"
                      "(column(11) > 0 && column(13) > 0 ? column(4+2*k) : 1/0) "
                      "with lines lw 1.5 lc k+1 title sprintf('point %d', k+1)");
    }
    if (nt > 0) {
      parts.push_back("for [k=0:3] '" + tcsv +
                      "' using (column(11) > 0 ? column(3+2*k) : 1/0):(column(11) > 0 ? column(4+2*k) : 1/0) "
                      "with points pt 7 ps 0.15 lc k+1 notitle");
    }
    if (have_sd) parts.push_back("$final using 1:2:3 with points pt 2 ps 2.5 lw 2 lc variable title 's_d (last)'");
    if (parts.empty()) {
      o << kEmptyPlot;
    } else {
      o << "plot ";
      for (size_t i = 0; i < parts.size(); ++i) o << (i ? ", \\\n     " : "") << parts[i];
      o << "\n";
    }
    RunGnuplot(p, o.str());
  }

  void ForcePlot() {
    Plot p;
    p.name = "force";
    p.figure = "force.png";
    p.title = "Force norm over time, contact phases marked";
    const uint64_t nt = WriteCsv("force_truth.csv", "tick,t_s,normal_force_n,min_n,peak_n (true, hfv/ground_truth)",
                                 rec_.truth, [&](std::ostream& o, const TruthRow& r) {
                                   o << r.tick << ',' << T(r.stamp_ns) << ',' << r.normal_force_n << ','
                                     << r.min_force_n << ',' << r.peak_force_n;
                                   return true;
                                 });
    const uint64_t nw = WriteCsv("force_filtered.csv", "tick,t_s,norm_n,fz_n,in_contact (PSM1/body/measured_cf)",
                                 rec_.wrench, [&](std::ostream& o, const WrenchRow& r) {
                                   o << r.tick << ',' << T(r.stamp_ns) << ',' << r.norm_n << ',' << r.fz_n << ','
                                     << (r.in_contact ? 1 : 0);
                                   return true;
                                 });
    p.series = {{"data/force_truth.csv", topics::kGroundTruth, nt, -1},
                {"data/force_filtered.csv", topics::kMeasuredCf, nw, -1}};
    std::ostringstream o;
    o << Preamble(p, "set terminal pngcairo size 1200,420 enhanced font 'sans,10' background rgb 'white'");
    o << "set title 'Contact force (red: approaching and pushing, SERVO; green: on target, dwell and stitch)'\n"
      << "set xlabel 'time [s]'\nset ylabel 'force [N]'\nset key top right opaque font ',9'\nset yrange [0:*]\n"
      << PhaseShading();
    std::vector<std::string> parts;
    if (nt > 0) {
      parts.push_back("'data/force_truth.csv' using 2:4:5 with filledcurves lc rgb '#b0b0e0' title 'true, min..max of the tick (1 kHz)'");
      parts.push_back("'data/force_truth.csv' using 2:3 with lines lw 1.2 lc rgb '#1f3fa0' title 'true normal force'");
    }
    if (nw > 0) parts.push_back("'data/force_filtered.csv' using 2:3 with lines lw 1 lc rgb '#e07000' title '|f| filtered (measured\\_cf)'");
    if (have_config_) {
      parts.push_back(std::to_string(config_.task().f_d_n()) + " with lines dt 2 lc rgb 'black' title 'f_d'");
    }
    if (nt == 0 && nw == 0) {
      o << kEmptyPlot;
      parts.clear();
    }
    if (!parts.empty()) {
      o << "plot ";
      for (size_t i = 0; i < parts.size(); ++i) o << (i ? ", \\\n     " : "") << parts[i];
      o << "\n";
    }
    RunGnuplot(p, o.str());
  }

  void ServoPlot() {
    Plot p;
    p.name = "servo_error";
    p.figure = "servo_error.png";
    p.title = "Servo error over time";
    const uint64_t n = WriteCsv("servo_error.csv", "tick,t_s,servo_error_px_rms,image_error_px_rms,mode,target_spot",
                                rec_.control, [&](std::ostream& o, const ControlRow& r) {
                                  o << r.tick << ',' << T(r.stamp_ns) << ',' << r.servo_error_px << ','
                                    << r.image_error_px << ',' << r.mode << ',' << r.target_spot;
                                  return true;
                                });
    p.series = {{"data/servo_error.csv", topics::kControlStatus, n, -1}};
    std::ostringstream o;
    o << Preamble(p, "set terminal pngcairo size 1200,380 enhanced font 'sans,10' background rgb 'white'");
    o << "set title 'Servo error |s* - s| and image error |s_d - s| (RMS per coordinate, hfv/control\\_status)'\n"
      << "set xlabel 'time [s]'\nset ylabel 'error [px]'\nset logscale y\nset key top right opaque font ',9'\n"
      << PhaseShading();
    if (n > 0) {
      o << "plot 'data/servo_error.csv' using 2:($3 > 0 ? $3 : 1/0) with lines lw 1.2 lc rgb '#1f3fa0' title 'servo error', \\\n"
        << "     'data/servo_error.csv' using 2:($4 > 0 ? $4 : 1/0) with lines lw 1 lc rgb '#909090' title 'image error', \\\n"
        << "     0.5 with lines dt 2 lc rgb 'black' title 'bar: 0.5 px'\n";
    } else {
      o << "unset logscale y\n" << kEmptyPlot;
    }
    RunGnuplot(p, o.str());
  }

  void JointPlot() {
    Plot p;
    p.name = "joints";
    p.figure = "joints.png";
    p.title = "Joint positions against their limits";
    const uint64_t n = WriteCsv("joints.csv", "tick,t_s,q1..q6,jaw (rad; q3 in m)", rec_.joints,
                                [&](std::ostream& o, const JointRow& r) {
                                  o << r.tick << ',' << T(r.stamp_ns);
                                  for (double q : r.q) o << ',' << q;
                                  return true;
                                });
    p.series = {{"data/joints.csv", topics::kMeasuredJs, n, -1}};
    std::ostringstream o;
    o << Preamble(p, "set terminal pngcairo size 1200,900 enhanced font 'sans,9' background rgb 'white'");
    o << "set multiplot layout 4,2 title 'Joint positions (PSM1/measured\\_js) and their limits (dashed, config)'\n"
      << "set key off\n";
    for (int j = 0; j < 7; ++j) {
      std::string name = j < 6 ? "q" + std::to_string(j + 1) : "jaw";
      std::string unit = j == 2 ? "m" : "rad";
      double lo = NAN, hi = NAN;
      if (have_config_) {
        if (j < 6 && j < config_.psm().joints_size()) {
          name += " " + config_.psm().joints(j).name();
          lo = config_.psm().joints(j).lower();
          hi = config_.psm().joints(j).upper();
        } else if (j == 6) {
          lo = config_.psm().jaw().lower_rad();
          hi = config_.psm().jaw().upper_rad();
        }
      }
      o << "set title '" << name << "' noenhanced\nset ylabel '" << unit << "'\n";
      if (j >= 5) o << "set xlabel 'time [s]'\n";
      if (n == 0) {
        o << kEmptyPlot;
        continue;
      }
      o << "plot 'data/joints.csv' using 2:" << (3 + j) << " with lines lw 1.2 lc rgb '#1f3fa0'";
      if (std::isfinite(lo)) o << ", " << lo << " with lines dt 2 lc rgb '#c00000', " << hi << " with lines dt 2 lc rgb '#c00000'";
      o << "\n";
    }
    o << "unset multiplot\n";
    RunGnuplot(p, o.str());
  }

  void Snapshots() {
    for (const auto& s : rec_.snapshots) {
      const std::string file = "snapshot_tick" + std::to_string(s.tick) + ".png";
      if (!cv::imwrite(dir_ + "/" + file, s.bgr)) throw ReportError(dir_ + "/" + file + ": cannot write");
      snapshot_files_.push_back(file);
    }
  }

  const TaskRow* TaskAt(uint64_t tick) const {
    const TaskRow* t = nullptr;
    for (const auto& r : rec_.task) {
      if (r.tick > tick) break;
      t = &r;
    }
    return t;
  }

  /// What a snapshot shows: start, touchdown on a spot (CONTACT_DWELL), a spot just marked done, or the phase.
  std::string SnapshotLabel(uint64_t tick, bool first) const {
    if (first) return "start";
    const TaskRow* prev = nullptr;
    const TaskRow* t = nullptr;
    for (const auto& r : rec_.task) {
      if (r.tick > tick) break;
      prev = t;
      t = &r;
    }
    if (t == nullptr) return "before the task";
    if (t->phase == 4) return "touchdown, spot " + std::to_string(t->current_spot);
    for (size_t k = 0; prev != nullptr && k < t->spots.size(); ++k) {
      if (t->spots[k] == 2 && prev->spots[k] != 2) return "spot " + std::to_string(k) + " done";
    }
    return TaskPhaseName(t->phase);
  }

  std::string SummaryTable() const {
    std::ostringstream o;
    const auto& s = summary_;
    o << "<p>" << s.spots_sutured() << " of " << s.spots_total() << " spots sutured, " << s.spots_meeting_bar()
      << " meeting the bar; end phase " << Html(s.end_phase()) << "; " << Fmt("%.2f", s.sim_time_s())
      << " s sim time in " << Fmt("%.2f", s.wall_time_s()) << " s wall (" << Fmt("%.1f", s.real_time_factor())
      << "x real time), " << s.ticks_judged() << " of " << s.ticks_total() << " ticks judged. Profile "
      << Html(s.profile()) << ", scenario " << Html(s.scenario()) << ", " << Html(s.clock_mode()) << ", features "
      << Html(s.feature_source()) << ", depth " << Html(s.depth_source()) << ", force " << Html(s.force_mode())
      << "; f_d " << Fmt("%.3g", s.desired_force_n()) << " N, f_max " << Fmt("%.3g", s.max_force_n()) << " N.";
    for (const auto& f : s.run_failed_bounds()) o << " <b>Run fails the bar: " << Html(f) << ".</b>";
    o << " Every figure is from ground truth on the true surface; placement and axis are the worst over the settled "
         "contact; the servo error is the controller's own (self-reported, no bound); the normals are the angles from "
         "the controller's estimates of the spot's inward normal (the camera's at the first contact, the force-refined "
         "one at the contact's end) to the true one (no bound; -: no contact, or no status of that tick).</p>\n";
    const double fd = s.desired_force_n();
    o << "<table class='summary'><tr><th>spot</th><th>sutured</th><th>attempts</th><th>time to contact [s]</th>"
         "<th>settle [s]<br>&le; "
      << Fmt("%.3g", s.bound_settle_s()) << "</th><th>time to done [s]</th><th>peak force [N]<br>&le; "
      << Fmt("%.3g", s.bound_peak_force_fraction() * fd) << "</th><th>peak friction [N]</th><th>mean |f - f_d| [N]<br>&le; "
      << Fmt("%.3g", s.bound_mean_force_error_fraction() * fd) << "</th><th>bounces<br>0</th><th>placement [mm]<br>&le; "
      << Fmt("%.3g", s.bound_placement_mm()) << "</th><th>axis [deg]<br>&le; " << Fmt("%.3g", s.bound_axis_deg())
      << "</th><th>image error [px]</th><th>servo error [px]<br>self-reported</th><th>camera normal [deg]<br>at contact</th>"
         "<th>refined normal [deg]<br>at the end</th><th>settled contact [s]</th>"
         "<th>IK failures</th><th>holds</th><th>meets bar</th><th>failed bounds</th></tr>\n";
    for (const auto& sp : s.spots()) {
      auto cell = [&](double v, const char* f, bool bad) {
        return std::string("<td") + (bad ? " class='bad'" : "") + ">" + Fmt(f, v) + "</td>";
      };
      o << "<tr class='" << (sp.meets_bar() ? "ok" : "bad") << "'><td>" << sp.spot() << "</td><td>"
        << (sp.sutured() ? "yes" : "no") << "</td><td>" << sp.attempts() << "</td>" << cell(sp.time_to_contact_s(), "%.2f", false)
        << (sp.settled() ? cell(sp.settle_s(), "%.2f", sp.settle_s() > s.bound_settle_s())
                         : std::string("<td class='bad'>not settled</td>"))
        << cell(sp.time_to_done_s(), "%.2f", false)
        << cell(sp.peak_force_n(), "%.3f", sp.peak_force_n() > s.bound_peak_force_fraction() * fd)
        << cell(sp.peak_tangential_force_n(), "%.3f", false)
        << cell(sp.mean_force_error_n(), "%.4f", sp.mean_force_error_n() > s.bound_mean_force_error_fraction() * fd)
        << cell(sp.bounces(), "%.0f", sp.bounces() > 0)
        << cell(sp.placement_error_mm(), "%.3f", sp.placement_error_mm() > s.bound_placement_mm())
        << cell(sp.axis_angle_deg(), "%.2f", sp.axis_angle_deg() > s.bound_axis_deg())
        << cell(sp.image_error_px(), "%.2f", false) << cell(sp.servo_error_px_reported(), "%.3f", false)
        << (sp.normal_camera_error_deg() >= 0.0 ? cell(sp.normal_camera_error_deg(), "%.2f", false) : "<td>-</td>")
        << (sp.normal_refined_error_deg() >= 0.0 ? cell(sp.normal_refined_error_deg(), "%.2f", false) : "<td>-</td>")
        << cell(sp.settled_s(), "%.2f", false) << "<td>" << sp.ik_failures() << "</td><td>" << sp.holds()
        << "</td><td>" << (sp.meets_bar() ? "yes" : "no") << "</td><td>";
      for (int i = 0; i < sp.failed_bounds_size(); ++i) o << (i ? "<br>" : "") << Html(sp.failed_bounds(i));
      o << "</td></tr>\n";
    }
    o << "</table>\n";
    return o.str();
  }

  void WriteHtml(const SpotSegments& segments) {
    std::ostringstream o;
    o << "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>\n<title>hfv run report</title>\n<style>\n"
         "body{font-family:sans-serif;margin:1.2em 2em;color:#222;background:#fff}\n"
         "h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ccc}\n"
         "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}\n"
         "th{background:#eee}tr.ok td:first-child{background:#c3ecc3}tr.bad td:first-child{background:#f6c3c3}\n"
         "td.bad{color:#b00000;font-weight:bold}.figs{display:flex;flex-wrap:wrap;gap:12px}\n"
         "figure{margin:0;max-width:560px}figure.wide{max-width:100%}figure.snap{max-width:330px}figcaption{font-size:0.8em;color:#444}img{max-width:100%}\n"
         ".warn{color:#b00000}#render-check.ok{color:#207020}#render-check.bad{color:#b00000;font-weight:bold}\n"
         "</style></head><body>\n";
    o << "<h1>hfv run report</h1>\n<p>Run folder <code>" << Html(options_.run_dir) << "</code>. Recording: "
      << (rec_.complete ? "complete" : "<span class='warn'>truncated</span>") << ", " << rec_.truth.size()
      << " ticks of ground truth, " << Fmt("%.2f", t_end_s_) << " s. Time axes: seconds from the first tick.</p>\n";
    for (const auto& w : result_->warnings) o << "<p class='warn'>" << Html(w) << "</p>\n";
    o << "<p>Contents: <a href='#summary'>summary</a> · <a href='#features'>features per spot</a> · "
         "<a href='#force'>force</a> · <a href='#servo_error'>servo error</a> · <a href='#joints'>joints</a> · "
         "<a href='#snapshots'>snapshots</a> · <a href='#data'>data</a></p>\n";
    o << "<h2 id='summary'>Summary: the bar, from ground truth on the true surface</h2>\n";
    o << (have_summary_ ? SummaryTable() : "<p class='warn'>no summary.json</p>\n");

    o << "<h2 id='features'>Features per spot (image plane)</h2>\n<p>The four end-effector landmark features s (hfv/features, "
         "valid samples) from the spot's selection until the next spot (dotted grey: home and retract), and the spot's desired features s_d "
         "(hfv/spot_targets: dots for every estimate, crosses for the last one). Pixels from the principal point, "
         "v down.</p>\n<div class='figs'>\n";
    for (const auto& p : plots_) {
      if (p.name.rfind("features_spot", 0) != 0) continue;
      o << "<figure><img src='report/" << p.figure << "' width='560' alt='" << Html(p.title) << "'><figcaption>" << Html(p.title)
        << ": " << p.series[0].rows << " feature samples, " << p.series[1].rows << " target samples</figcaption></figure>\n";
    }
    if (segments.Spots().empty()) o << "<p class='warn'>the task state never named a spot</p>\n";
    o << "</div>\n";
    for (const auto& p : plots_) {
      if (p.name.rfind("features_spot", 0) == 0) continue;
      o << "<h2 id='" << p.name << "'>" << Html(p.title) << "</h2>\n<figure class='wide'><img src='report/" << p.figure << "' alt='" << Html(p.title)
        << "'></figure>\n";
    }
    o << "<h2 id='snapshots'>Camera snapshots</h2>\n<p>The frames hfv-record kept (ECM/image_raw at its snapshot ticks and events): "
         "red landmarks mark the target spot, green the spots done.</p>\n<div class='figs'>\n";
    for (size_t i = 0; i < rec_.snapshots.size(); ++i) {
      const Snapshot& s = rec_.snapshots[i];
      const TaskRow* t = TaskAt(s.tick);
      o << "<figure class='snap'><img src='report/" << snapshot_files_[i] << "' width='" << s.bgr.cols / 2 << "' alt='tick "
        << s.tick << "'><figcaption><b>" << Html(SnapshotLabel(s.tick, i == 0)) << "</b>: tick " << s.tick << ", "
        << Fmt("%.2f", T(s.stamp_ns)) << " s";
      if (t != nullptr) {
        o << ", " << TaskPhaseName(t->phase) << ", current spot " << t->current_spot << "; spots:";
        for (uint32_t k = 0; k < std::min<uint32_t>(t->spot_count, 8); ++k) o << " " << k << " " << SpotStatusName(t->spots[k]);
      }
      o << "</figcaption></figure>\n";
    }
    if (rec_.snapshots.empty()) o << "<p class='warn'>the recording holds no camera frames</p>\n";
    o << "</div>\n<h2 id='data'>Data behind the plots</h2>\n<table><tr><th>figure</th><th>topic</th><th>CSV</th>"
         "<th>rows</th><th>read by gnuplot</th></tr>\n";
    for (const auto& p : plots_) {
      for (const auto& s : p.series) {
        o << "<tr><td>" << p.figure << "</td><td>" << Html(s.topic) << "</td><td><a href='report/" << s.csv << "'>" << s.csv
          << "</a></td><td>" << s.rows << "</td><td>" << s.read_by_gnuplot << "</td></tr>\n";
      }
    }
    o << "</table>\n<p>Messages in the recording per topic:";
    for (const auto& [topic, n] : rec_.messages_per_topic) o << " " << Html(topic) << " " << n << ";";
    o << "</p>\n<p id='render-check'>figures: not checked (scripts off)</p>\n"
         "<script>\nwindow.addEventListener('load', function () {\n"
         "  var imgs = document.images, ok = 0, bad = [];\n"
         "  for (var i = 0; i < imgs.length; ++i) {\n"
         "    if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++; else bad.push(imgs[i].getAttribute('src'));\n"
         "  }\n  var el = document.getElementById('render-check');\n"
         "  el.textContent = 'figures loaded: ' + ok + ' of ' + imgs.length + (bad.length ? '; missing: ' + bad.join(', ') : '');\n"
         "  el.className = bad.length ? 'bad' : 'ok';\n"
         "  console.log('hfv-report render-check: figures loaded ' + ok + ' of ' + imgs.length);\n"
         "  if (bad.length) console.error('hfv-report: figures missing: ' + bad.join(', '));\n});\n</script>\n"
         "</body></html>\n";
    result_->html_path = options_.run_dir + "/report.html";
    std::ofstream f(result_->html_path);
    if (!(f << o.str())) throw ReportError(result_->html_path + ": cannot write");
  }

  Options options_;
  Result* result_;
  std::string dir_, data_;
  Recording rec_;
  report::RunSummary summary_;
  bool have_summary_ = false;
  config::System config_;
  bool have_config_ = false;
  int64_t t0_ns_ = 0;
  double t_end_s_ = 0.0;
  std::vector<PhaseSpan> spans_;
  std::vector<Plot> plots_;
  std::vector<std::string> snapshot_files_;
};

}  // namespace

Result BuildReport(const Options& options) {
  Result result;
  Builder(options, &result).Build();
  return result;
}

}  // namespace hfv::reporting
