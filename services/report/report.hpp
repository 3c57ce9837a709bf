// hfv-report: an HTML page with plots of one run, built from its recording (run.mcap), summary
// (summary.json, hfv.report.RunSummary) and config (config.pbtxt) in the run folder (deploy/demo's output).
//
// What it writes into RUN_DIR:
//   report.html                 the page (static; a short script only reports which figures failed to load)
//   report/data/<plot>.csv      the samples each plot draws, one row per recorded message ('#' header line)
//   report/data/<plot>.count    how many records gnuplot itself read from each CSV (its `stats`), so that
//                               "the plot holds every recorded sample" can be checked from outside
//   report/<plot>.gp, .log      the gnuplot script of each figure and what gnuplot printed
//   report/<plot>.svg|.png      the figures; report/snapshot_tick<N>.png the recorded camera frames
// Plots (docs/METHOD.md §Task): per spot, the four end-effector features (hfv/features) converging onto the
// target quartet s_d (hfv/spot_targets) in the image plane; the true normal force (hfv/ground_truth, end of
// tick with the tick's 1 kHz min..max) and the filtered force norm (PSM1/body/measured_cf) over time with the
// task phases shaded (red: SERVO, approaching and pushing; green: CONTACT_DWELL and STITCH, on target); the
// servo and image errors (hfv/control_status); the joint positions (PSM1/measured_js) against the config's
// limits; the endoscope (ECM/measured_js: yaw, pitch, insertion, roll against the config's limits) and the
// camera pose in the world (ECM/measured_cp X_EC, put in W by the config's ecm.x_we: X_WC = X_WE X_EC), with a
// line saying whether the ECM moved at all; the camera snapshots (ECM/image_raw); the summary table.
//
// A tick belongs to a spot's plots from the tick the task state (hfv/task_state) first names that spot as
// current until it names another one; ticks before the first named spot belong to the first spot, ticks after
// the last one (return home, DONE) to the last one. So every feature message lands in exactly one spot plot.
//
// Not real-time: a batch tool (files, allocation, child processes). Errors throw ReportError.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <hfv/msg/hfv.h>
#include <opencv2/core.hpp>

namespace hfv::reporting {

class ReportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct FeatureRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  std::array<double, 8> s_px{};  ///< (u1, v1, ..., u4, v4) relative to the principal point
  bool valid = false;
};

/// One hfv/spot_targets message: s_d of every spot id it holds (index = spot id, at most 8).
struct TargetsRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  std::array<std::array<double, 8>, hfv::msg::kMaxSpots> s_d_px{};
  std::array<bool, hfv::msg::kMaxSpots> valid{};  ///< the message holds the spot and its s_d is valid
};

struct TruthRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  double normal_force_n = 0.0, min_force_n = 0.0, peak_force_n = 0.0;
};

struct WrenchRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  double norm_n = 0.0, fz_n = 0.0;
  bool in_contact = false;
};

struct ControlRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  double servo_error_px = 0.0, image_error_px = 0.0;
  uint32_t mode = 0;
  int32_t target_spot = -1;
};

struct JointRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  std::array<double, 7> q{};
};

/// One ECM/measured_js message: the ECM's yaw, pitch [rad], insertion [m], roll [rad].
struct EcmJointRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  std::array<double, 4> q{};
};

/// One ECM/measured_cp message: X_EC, the camera C in the ECM base E.
struct CameraPoseRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  std::array<double, 3> p_EC_m{};
  std::array<double, 4> q_EC_xyzw{};
  bool valid = false;
};

struct TaskRow {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  uint32_t phase = 0;
  int32_t current_spot = -1;
  uint32_t spot_count = 0;
  std::array<uint32_t, hfv::msg::kMaxSpots> spots{};
};

struct Snapshot {
  uint64_t tick = 0;
  int64_t stamp_ns = 0;
  cv::Mat bgr;  ///< the frame in OpenCV's channel order
};

/// The decoded recording: the topics the report draws, in file order (hfv-record writes in arrival order).
struct Recording {
  std::map<std::string, uint64_t> messages_per_topic;  ///< every channel of the file
  std::vector<FeatureRow> features;
  std::vector<TargetsRow> targets;
  std::vector<TruthRow> truth;
  std::vector<WrenchRow> wrench;
  std::vector<ControlRow> control;
  std::vector<JointRow> joints;
  std::vector<EcmJointRow> ecm_joints;
  std::vector<CameraPoseRow> camera_poses;
  std::vector<TaskRow> task;
  std::vector<Snapshot> snapshots;
  uint64_t undecodable = 0;  ///< messages of the drawn topics that did not deserialise (counted, skipped)
  bool complete = false;     ///< the file ended properly (a truncated file is read up to its last chunk)
};

/// Reads `mcap_path` (CRCs checked; a truncated file is read as far as it goes). Throws ReportError.
Recording ReadRecording(const std::string& mcap_path);

struct Options {
  std::string run_dir;
  std::string gnuplot = "gnuplot";
};

/// What was written.
struct Result {
  std::string html_path;
  std::vector<std::string> warnings;  ///< e.g. no summary.json; the page says so too
};

/// Builds the report of the run in options.run_dir (see the file comment). Throws ReportError naming the file
/// or the gnuplot script that failed.
Result BuildReport(const Options& options);

}  // namespace hfv::reporting
