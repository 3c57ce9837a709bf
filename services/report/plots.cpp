// The report's figures: a CSV per series, a gnuplot script per figure (run, and its record counts checked),
// the camera snapshots.
#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "dds/topics.hpp"
#include "report/builder.hpp"

namespace hfv::reporting::internal {

namespace topics = hfv::dds::topics;

namespace {
/// One gnuplot `plot` command of these parts, one per line; kEmptyPlot when there are none.
void WritePlotCommand(std::ostream& o, const std::vector<std::string>& parts) {
  if (parts.empty()) {
    o << kEmptyPlot;
    return;
  }
  o << "plot ";
  for (size_t i = 0; i < parts.size(); ++i) o << (i ? ", \\\n     " : "") << parts[i];
  o << "\n";
}

/// One panel of a joint multiplot: column `column` of `csv` over time (column 2), with the limits lo, hi dashed
/// when finite; kEmptyPlot when `empty`.
std::string JointPanel(const std::string& csv, int column, const std::string& title, const std::string& unit,
                       double lo, double hi, bool empty) {
  std::ostringstream o;
  o << "set title '" << title << "' noenhanced\nset ylabel '" << unit << "'\n";
  if (empty) return o.str() + kEmptyPlot;
  o << "plot '" << csv << "' using 2:" << column << " with lines lw 1.2 lc rgb '#1f3fa0'";
  if (std::isfinite(lo)) o << ", " << lo << " with lines dt 2 lc rgb '#c00000', " << hi << " with lines dt 2 lc rgb '#c00000'";
  o << "\n";
  return o.str();
}
}  // namespace

void Builder::BuildPhaseSpans() {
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

// gnuplot objects shading the contact phases: red SERVO (approach, push), green CONTACT_DWELL / STITCH.
std::string Builder::PhaseShading() const {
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

// The script's preamble: terminal, output, CSV format, and gnuplot's own count of each series' records
// (into data/<name>.count, one number per series, in order).
std::string Builder::Preamble(const Plot& p, const std::string& terminal) const {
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

void Builder::RunGnuplot(Plot& p, const std::string& script) {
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

void Builder::FeaturePlot(int spot, const SpotSegments& seg) {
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
    const bool valid = spot < static_cast<int>(hfv::msg::kMaxSpots) && r.valid[spot];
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
  p.series = {{fcsv, topics::kFeatures.name, nf, -1}, {tcsv, topics::kSpotTargets.name, nt, -1}};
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
  WritePlotCommand(o, parts);
  RunGnuplot(p, o.str());
}

void Builder::ForcePlot() {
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
  p.series = {{"data/force_truth.csv", topics::kGroundTruth.name, nt, -1},
              {"data/force_filtered.csv", topics::kMeasuredCf.name, nw, -1}};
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
  if (nt == 0 && nw == 0) parts.clear();  // f_d alone is no figure
  WritePlotCommand(o, parts);
  RunGnuplot(p, o.str());
}

void Builder::ServoPlot() {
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
  p.series = {{"data/servo_error.csv", topics::kControlStatus.name, n, -1}};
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

void Builder::JointPlot() {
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
  p.series = {{"data/joints.csv", topics::kMeasuredJs.name, n, -1}};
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
    if (j >= 5) o << "set xlabel 'time [s]'\n";
    o << JointPanel("data/joints.csv", 3 + j, name, unit, lo, hi, n == 0);
  }
  o << "unset multiplot\n";
  RunGnuplot(p, o.str());
}

frames::Pose Builder::CameraInWorld(const CameraPoseRow& r) const {
  return X_WE_ * frames::FromPositionQuaternion(r.p_EC_m.data(), r.q_EC_xyzw.data());
}

namespace {
/// Fmt without a "-" on a value that rounds to zero.
std::string FmtZ(const char* f, double v) {
  std::string t = Fmt(f, v);
  if (t[0] == '-' && t.find_first_not_of("-0.") == std::string::npos) t.erase(0, 1);
  return t;
}
constexpr const char* kEcmJointNames[4] = {"yaw", "pitch", "insertion", "roll"};
/// Angle [deg] between two unit vectors, and of the rotation R_a^T R_b.
double AngleDeg(const frames::Vec3& a, const frames::Vec3& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}
double RotationDeg(const frames::Pose& a, const frames::Pose& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180.0 / M_PI;
}
}  // namespace

std::string Builder::EcmMotion() const {
  const auto& js = rec_.ecm_joints;
  const auto& cp = rec_.camera_poses;
  if (js.empty() && cp.empty()) {
    return "The recording holds no ECM/measured_js or ECM/measured_cp sample: the endoscope's path is not known.";
  }
  // Excursions from the first sample: bit-identical samples are a held ECM (the sim's FK of held joints).
  std::array<double, 4> lo{}, hi{};
  double joint_excursion = 0.0;
  if (!js.empty()) {
    lo = hi = js.front().q;
    for (const auto& r : js) {
      for (size_t i = 0; i < 4; ++i) {
        lo[i] = std::min(lo[i], r.q[i]);
        hi[i] = std::max(hi[i], r.q[i]);
        joint_excursion = std::max(joint_excursion, hi[i] - lo[i]);
      }
    }
  }
  double travel_mm = 0.0, turn_deg = 0.0, rotation_deg = 0.0;
  frames::Pose X_WC0 = frames::Pose::Identity();
  if (!cp.empty()) {
    X_WC0 = CameraInWorld(cp.front());
    for (const auto& r : cp) {
      const frames::Pose X_WC = CameraInWorld(r);
      travel_mm = std::max(travel_mm, 1e3 * (X_WC.translation() - X_WC0.translation()).norm());
      turn_deg = std::max(turn_deg, AngleDeg(X_WC0.linear().col(2), X_WC.linear().col(2)));
      rotation_deg = std::max(rotation_deg, RotationDeg(X_WC0, X_WC));
    }
  }
  const char* frame = have_config_ ? "W" : "E (no config: X_WE unknown)";
  std::ostringstream o;
  if (joint_excursion == 0.0 && travel_mm < 1e-9 && rotation_deg < 1e-9) {
    o << "The ECM never moved: over its " << js.size() << " joint samples";
    if (!js.empty()) o << " (ticks " << js.front().tick << " to " << js.back().tick << ")";
    o << " it held";
    if (!js.empty()) {
      o << " yaw " << FmtZ("%.4f", lo[0]) << " rad, pitch " << FmtZ("%.4f", lo[1]) << " rad, insertion "
        << FmtZ("%.4f", lo[2]) << " m, roll " << FmtZ("%.4f", lo[3]) << " rad";
    }
    if (!cp.empty()) {
      const frames::Vec3 p = 1e3 * X_WC0.translation(), d = X_WC0.linear().col(2);
      o << (js.empty() ? "" : ",") << " the camera at (" << FmtZ("%.1f", p.x()) << ", " << FmtZ("%.1f", p.y()) << ", "
        << FmtZ("%.1f", p.z()) << ") mm in " << frame << " looking along (" << FmtZ("%.3f", d.x()) << ", "
        << FmtZ("%.3f", d.y()) << ", " << FmtZ("%.3f", d.z()) << ")";
    }
    o << ".";
    return o.str();
  }
  o << "The ECM moved:";
  if (!js.empty()) {
    for (size_t i = 0; i < 4; ++i) {
      o << (i ? "," : "") << " " << kEcmJointNames[i] << " " << FmtZ("%.4f", lo[i]) << " to " << FmtZ("%.4f", hi[i])
        << (i == 2 ? " m" : " rad");
    }
  }
  if (!cp.empty()) {
    o << (js.empty() ? "" : ";") << " the camera went up to " << FmtZ("%.1f", travel_mm)
      << " mm from its first position (in " << frame << "), its view axis turned up to " << FmtZ("%.2f", turn_deg)
      << " deg and its orientation up to " << FmtZ("%.2f", rotation_deg) << " deg";
  }
  o << ".";
  return o.str();
}

void Builder::EcmPlot() {
  Plot p;
  p.name = "ecm";
  p.figure = "ecm.png";
  p.title = "Endoscope (ECM): joints and camera pose over time";
  const uint64_t nj = WriteCsv("ecm_joints.csv", "tick,t_s,yaw_rad,pitch_rad,insertion_m,roll_rad (ECM/measured_js)",
                               rec_.ecm_joints, [&](std::ostream& o, const EcmJointRow& r) {
                                 o << r.tick << ',' << T(r.stamp_ns);
                                 for (double q : r.q) o << ',' << q;
                                 return true;
                               });
  const frames::Pose X_WC0 =
      rec_.camera_poses.empty() ? frames::Pose::Identity() : CameraInWorld(rec_.camera_poses.front());
  const uint64_t nc = WriteCsv(
      "camera_pose.csv",
      std::string("tick,t_s,x_mm,y_mm,z_mm (camera C in ") + (have_config_ ? "W" : "E") +
          "),dx,dy,dz (view axis z_C),view_turn_deg,rotation_deg (from the first sample),valid,azimuth_deg,"
          "elevation_deg (of z_C; ECM/measured_cp)",
      rec_.camera_poses, [&](std::ostream& o, const CameraPoseRow& r) {
        const frames::Pose X_WC = CameraInWorld(r);
        const frames::Vec3 p_mm = 1e3 * X_WC.translation(), d = X_WC.linear().col(2);
        o << r.tick << ',' << T(r.stamp_ns) << ',' << p_mm.x() << ',' << p_mm.y() << ',' << p_mm.z() << ',' << d.x()
          << ',' << d.y() << ',' << d.z() << ',' << AngleDeg(X_WC0.linear().col(2), d) << ','
          << RotationDeg(X_WC0, X_WC) << ',' << (r.valid ? 1 : 0) << ',' << std::atan2(d.y(), d.x()) * 180.0 / M_PI
          << ',' << std::asin(std::clamp(d.z(), -1.0, 1.0)) * 180.0 / M_PI;
        return true;
      });
  p.series = {{"data/ecm_joints.csv", topics::kEcmMeasuredJs.name, nj, -1},
              {"data/camera_pose.csv", topics::kEcmMeasuredCp.name, nc, -1}};
  p.caption = EcmMotion() +
              " Joints from ECM/measured_js against their limits (dashed, config); the camera pose is "
              "ECM/measured_cp (X_EC) put in the world by the config's ecm.x_we (X_WC = X_WE X_EC).";
  std::ostringstream o;
  o << Preamble(p, "set terminal pngcairo size 1200,820 enhanced font 'sans,9' background rgb 'white'");
  o << "set multiplot layout 3,2 title 'Endoscope: ECM/measured\\_js and the camera pose (ECM/measured\\_cp) over "
       "time'\nset key off\n";
  for (int j = 0; j < 4; ++j) {
    std::string name = kEcmJointNames[j];
    double lo = NAN, hi = NAN;
    if (have_config_ && j < config_.ecm().joints_size()) {
      lo = config_.ecm().joints(j).lower();
      hi = config_.ecm().joints(j).upper();
    }
    o << JointPanel("data/ecm_joints.csv", 3 + j, "ECM " + name, j == 2 ? "m" : "rad", lo, hi, nj == 0);
  }
  o << "set xlabel 'time [s]'\nset key outside below horizontal font ',8'\n";
  o << "set title 'camera position in " << (have_config_ ? "W" : "E (no config)") << "'\nset ylabel 'mm'\n";
  if (nc == 0) {
    o << kEmptyPlot << kEmptyPlot;
  } else {
    o << "plot for [k=0:2] 'data/camera_pose.csv' using 2:(column(3+k)) with lines lw 1.2 lc k+1 "
         "title word('x y z', k+1)\n";
    o << "set title 'camera view axis z_C: azimuth, elevation; turn from the first sample'\nset ylabel 'deg'\n"
      << "plot 'data/camera_pose.csv' using 2:12 with lines lw 1.2 lc rgb '#1f3fa0' title 'azimuth atan2(d_y, d_x)', \\\n"
      << "     'data/camera_pose.csv' using 2:13 with lines lw 1.2 lc rgb '#2a9d2a' title 'elevation asin(d_z)', \\\n"
      << "     'data/camera_pose.csv' using 2:9 with lines lw 1 lc rgb '#c00000' title 'view axis turned', \\\n"
      << "     'data/camera_pose.csv' using 2:10 with lines lw 1 dt 2 lc rgb '#e07000' title 'rotation turned'\n";
  }
  o << "unset multiplot\n";
  RunGnuplot(p, o.str());
}

void Builder::Snapshots() {
  for (const auto& s : rec_.snapshots) {
    const std::string file = "snapshot_tick" + std::to_string(s.tick) + ".png";
    if (!cv::imwrite(dir_ + "/" + file, s.bgr)) throw ReportError(dir_ + "/" + file + ": cannot write");
    snapshot_files_.push_back(file);
  }
}

}  // namespace hfv::reporting::internal
