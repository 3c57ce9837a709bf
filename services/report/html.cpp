// The report's page: report.html with the summary table, the figures, the snapshots and the data behind them.
#include <algorithm>
#include <fstream>
#include <sstream>

#include "report/builder.hpp"

namespace hfv::reporting::internal {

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

// What a snapshot shows: start, touchdown on a spot (CONTACT_DWELL), a spot just marked done, or the phase.
std::string Builder::SnapshotLabel(uint64_t tick, bool first) const {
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
  return PhaseName(t->phase);
}

std::string Builder::SummaryTable() const {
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

void Builder::WriteHtml(const SpotSegments& segments) {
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
       "<a href='#force'>force</a> · <a href='#servo_error'>servo error</a> · <a href='#joints'>joints</a> · <a href='#ecm'>endoscope</a> · "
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
    o << "<h2 id='" << p.name << "'>" << Html(p.title) << "</h2>\n<figure class='wide'><img src='report/" << p.figure
      << "' alt='" << Html(p.title) << "'>";
    if (!p.caption.empty()) o << "<figcaption id='" << p.name << "_caption'>" << Html(p.caption) << "</figcaption>";
    o << "</figure>\n";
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
      o << ", " << PhaseName(t->phase) << ", current spot " << t->current_spot << "; spots:";
      for (uint32_t k = 0; k < std::min<uint32_t>(t->spot_count, hfv::msg::kMaxSpots); ++k) o << " " << k << " " << SpotStatusName(t->spots[k]);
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

}  // namespace hfv::reporting::internal
