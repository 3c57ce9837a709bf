#include "metrics/run_metrics.hpp"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace hfv::metrics {
namespace {

// Values of idl/hfv.idl (kept here so that this library does not depend on the generated DDS types).
constexpr std::uint32_t kPhaseServo = 3;
constexpr std::uint32_t kPhaseDwell = 4;
constexpr std::uint32_t kPhaseStitch = 5;
constexpr std::uint32_t kPhaseRetract = 6;
constexpr std::uint32_t kPhaseHold = 8;
constexpr std::uint32_t kSpotDone = 2;

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

std::string Fmt(const char* name, double value, const char* op, double bound) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "%s %.4g %s %.4g", name, value, op, bound);
  return buf;
}

report::SpotSummary SpotFigures(const RunInfo& info, const std::vector<TickSample>& samples, int spot) {
  report::SpotSummary s;
  s.set_spot(static_cast<std::uint32_t>(spot));
  const double f_d = info.f_d_n;
  const double bounce_f = std::max(info.bounds.bounce_force_fraction * f_d, info.bounds.min_contact_force_n);
  const size_t n = samples.size();
  const size_t none = std::numeric_limits<size_t>::max();
  size_t first_named = none, first_servo = none, touchdown = none, done_at = none;
  double contact_time = 0.0;
  double peak = 0.0;
  std::uint32_t ik_failures = 0, holds = 0, bounces = 0, attempts = 0;
  bool prev_hold = false, prev_servo = false;
  std::uint32_t prev_phase = 0;
  int below = 0;
  bool contact_seen = false;
  // The last contiguous dwell.
  size_t dwell_begin = none, dwell_end = none, run_begin = none;
  for (size_t k = 0; k < n; ++k) {
    const TickSample& t = samples[k];
    if (done_at == none && t.spot_status[static_cast<size_t>(spot)] == kSpotDone) done_at = k;
    const bool mine = t.current_spot == spot;
    const bool in_dwell = mine && t.phase == kPhaseDwell;
    if (in_dwell && run_begin == none) run_begin = k;
    if (!in_dwell && run_begin != none) {
      dwell_begin = run_begin;
      dwell_end = k - 1;
      run_begin = none;
    }
    if (!mine) {
      prev_hold = false;
      prev_servo = false;
      prev_phase = t.phase;
      continue;
    }
    if (first_named == none) first_named = k;
    const bool servo = t.phase == kPhaseServo;
    if (servo && !prev_servo && prev_phase != kPhaseHold) attempts++;  // back from a hold: the same attempt
    prev_servo = servo;
    prev_phase = t.phase;
    if (servo && first_servo == none) first_servo = k;
    if (t.ik_failure) ik_failures++;
    if (t.controller_holding && !prev_hold) holds++;
    prev_hold = t.controller_holding;
    const bool approach_to_retract =
        t.phase == kPhaseServo || t.phase == kPhaseDwell || t.phase == kPhaseStitch || t.phase == kPhaseRetract;
    const bool servo_or_dwell = t.phase == kPhaseServo || t.phase == kPhaseDwell;
    for (size_t j = 0; j < t.normal_force_n.size(); ++j) {
      const double f = t.normal_force_n[j];
      if (approach_to_retract) peak = std::max(peak, f);
      if (!servo_or_dwell) {
        below = 0;
        continue;
      }
      if (!contact_seen && f >= bounce_f) {
        contact_seen = true;
        touchdown = k;
        // Sample j of tick k: the tick's samples end at its sim time.
        contact_time = t.sim_time_s - static_cast<double>(t.normal_force_n.size() - 1 - j) * t.step_s;
      }
      if (!contact_seen) continue;
      if (f < bounce_f) {
        if (++below == info.bounds.bounce_samples + 1) bounces++;
      } else {
        below = 0;
      }
    }
  }
  if (run_begin != none) {
    dwell_begin = run_begin;
    dwell_end = n - 1;
  }
  s.set_attempts(attempts);
  s.set_sutured(done_at != none);
  s.set_peak_force_n(peak);
  s.set_bounces(bounces);
  s.set_ik_failures(ik_failures);
  s.set_holds(holds);
  if (first_servo != none && contact_seen) {
    s.set_time_to_contact_s(contact_time - samples[first_servo].sim_time_s);
  }
  if (first_named != none && done_at != none) {
    s.set_time_to_done_s(samples[done_at].sim_time_s - samples[first_named].sim_time_s);
  }
  if (touchdown != none) {
    const double c = std::clamp(samples[touchdown].tool_z_W.normalized().dot(-frames::Vec3::UnitZ()), -1.0, 1.0);
    s.set_axis_angle_deg(std::acos(c) * kRadToDeg);
  }
  if (dwell_begin != none && info.dwell_window_s > 0.0) {
    // Only the judged window: the last dwell_window_s of the run (whole ticks).
    while (dwell_begin < dwell_end &&
           samples[dwell_end].sim_time_s - samples[dwell_begin].sim_time_s + samples[dwell_begin].step_s *
                   static_cast<double>(samples[dwell_begin].normal_force_n.size()) >
               info.dwell_window_s + 1e-9) {
      ++dwell_begin;
    }
  }
  if (dwell_begin != none) {
    double sum = 0.0;
    size_t count = 0;
    for (size_t k = dwell_begin; k <= dwell_end; ++k) {
      for (double f : samples[k].normal_force_n) {
        sum += std::abs(f - f_d);
        ++count;
      }
    }
    s.set_mean_force_error_n(count > 0 ? sum / static_cast<double>(count) : 0.0);
    s.set_dwell_s(samples[dwell_end].sim_time_s - samples[dwell_begin].sim_time_s +
                  static_cast<double>(samples[dwell_begin].normal_force_n.size()) * samples[dwell_begin].step_s);
    s.set_servo_error_px(samples[dwell_end].servo_error_px);
    if (static_cast<size_t>(spot) < info.spot_centres_W.size()) {
      const frames::Vec3 d = samples[dwell_end].tip_W - info.spot_centres_W[static_cast<size_t>(spot)];
      s.set_placement_error_mm(1e3 * std::hypot(d.x(), d.y()));
    }
  }
  // The bar.
  const Bounds& b = info.bounds;
  auto fail = [&](const std::string& why) { s.add_failed_bounds(why); };
  if (!s.sutured()) fail("not sutured");
  if (dwell_begin == none) fail("no dwell");
  if (touchdown == none) fail("no contact");
  if (s.mean_force_error_n() > b.mean_force_error_fraction * f_d) {
    fail(Fmt("mean_force_error_n", s.mean_force_error_n(), ">", b.mean_force_error_fraction * f_d));
  }
  if (s.peak_force_n() > b.peak_force_fraction * f_d) {
    fail(Fmt("peak_force_n", s.peak_force_n(), ">", b.peak_force_fraction * f_d));
  }
  if (s.bounces() > 0) fail(Fmt("bounces", s.bounces(), ">", 0));
  if (s.servo_error_px() > b.servo_error_px) fail(Fmt("servo_error_px", s.servo_error_px(), ">", b.servo_error_px));
  if (s.placement_error_mm() > b.placement_mm) {
    fail(Fmt("placement_error_mm", s.placement_error_mm(), ">", b.placement_mm));
  }
  if (s.axis_angle_deg() > b.axis_deg) fail(Fmt("axis_angle_deg", s.axis_angle_deg(), ">", b.axis_deg));
  s.set_meets_bar(s.failed_bounds_size() == 0);
  return s;
}

}  // namespace

report::RunSummary ComputeSummary(const RunInfo& info, const std::vector<TickSample>& samples) {
  report::RunSummary r;
  const int spots = static_cast<int>(info.spot_centres_W.size());
  std::uint32_t sutured = 0, meeting = 0;
  for (int i = 0; i < spots; ++i) {
    *r.add_spots() = SpotFigures(info, samples, i);
    if (r.spots(i).sutured()) sutured++;
    if (r.spots(i).meets_bar()) meeting++;
  }
  r.set_spots_total(static_cast<std::uint32_t>(spots));
  r.set_spots_sutured(sutured);
  r.set_spots_meeting_bar(meeting);
  r.set_desired_force_n(info.f_d_n);
  r.set_max_force_n(info.f_max_n);
  r.set_ticks(samples.size());
  r.set_sim_time_s(samples.empty() ? 0.0 : samples.back().sim_time_s);
  r.set_all_met_bar(spots > 0 && meeting == static_cast<std::uint32_t>(spots));
  r.set_bound_mean_force_error_fraction(info.bounds.mean_force_error_fraction);
  r.set_bound_peak_force_fraction(info.bounds.peak_force_fraction);
  r.set_bound_servo_error_px(info.bounds.servo_error_px);
  r.set_bound_placement_mm(info.bounds.placement_mm);
  r.set_bound_axis_deg(info.bounds.axis_deg);
  return r;
}

std::string FormatTable(const report::RunSummary& r) {
  std::ostringstream o;
  char line[512];
  std::snprintf(line, sizeof line, "%-4s %-7s %-4s %9s %9s %9s %10s %7s %9s %9s %8s %4s %5s  %s\n", "spot",
                "sutured", "try", "contact_s", "done_s", "peak_N", "mean|e|_N", "bounce", "servo_px", "place_mm",
                "axis_deg", "ikf", "holds", "bar");
  o << line;
  for (const auto& s : r.spots()) {
    std::string bar = s.meets_bar() ? "ok" : "FAIL:";
    for (const auto& f : s.failed_bounds()) bar += " [" + f + "]";
    std::snprintf(line, sizeof line, "%-4u %-7s %-4u %9.2f %9.2f %9.3f %10.4f %7u %9.3f %9.3f %8.2f %4u %5u  %s\n",
                  s.spot(), s.sutured() ? "yes" : "no", s.attempts(), s.time_to_contact_s(), s.time_to_done_s(),
                  s.peak_force_n(), s.mean_force_error_n(), s.bounces(), s.servo_error_px(), s.placement_error_mm(),
                  s.axis_angle_deg(), s.ik_failures(), s.holds(), bar.c_str());
    o << line;
  }
  std::snprintf(line, sizeof line,
                "sutured %u/%u, meeting the bar %u/%u; f_d %.3f N; sim time %.2f s, wall %.2f s, x%.1f real time\n",
                r.spots_sutured(), r.spots_total(), r.spots_meeting_bar(), r.spots_total(), r.desired_force_n(),
                r.sim_time_s(), r.wall_time_s(), r.real_time_factor());
  o << line;
  return o.str();
}

std::string ToJson(const report::RunSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(summary, &out, options);
  if (!status.ok()) return "{}";
  return out;
}

}  // namespace hfv::metrics
