#include "metrics/run_metrics.hpp"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "enums/wire_enums.hpp"

namespace hfv::metrics {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr size_t kNone = std::numeric_limits<size_t>::max();

std::string Fmt(const char* name, double value, const char* op, double bound) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "%s %.4g %s %.4g", name, value, op, bound);
  return buf;
}

/// A sample of the record: tick index k, sample j within it.
struct At {
  size_t k = kNone;
  size_t j = 0;
  bool valid() const { return k != kNone; }
};

double SampleTime(const TickSample& t, size_t j) {
  return t.sim_time_s - static_cast<double>(t.normal_force_n.size() - 1 - j) * t.step_s;
}

/// One approach of a spot: its ticks [begin, end) of the record (end: the next attempt's start or the record's
/// end), its first contact and where its contact ends (the first RETRACT tick, or the first tick no longer
/// naming the spot).
struct Attempt {
  size_t begin = 0, end = 0;
  At contact;
  size_t contact_end = kNone;  // tick index; the contact is [contact, (contact_end, 0))
};

double AngleDeg(const frames::Vec3& a, const frames::Vec3& b) {
  const double na = a.norm(), nb = b.norm();
  if (!(na > 0.0) || !(nb > 0.0)) return 180.0;
  return std::acos(std::clamp(a.dot(b) / (na * nb), -1.0, 1.0)) * kRadToDeg;
}

/// The angle between a normal the controller reported in R, turned into W, and the spot's true inward normal;
/// -1 when the report is not a finite, non-zero vector.
double NormalErrorDeg(const frames::Pose& X_WR, const frames::Vec3& n_R, const frames::Vec3& inward_W) {
  if (!n_R.allFinite() || !(n_R.norm() > 0.0)) return -1.0;
  return AngleDeg(X_WR.linear() * n_R, inward_W);
}

/// RMS over the 4 landmarks of the distance between the true image and the image with the tool at X_WT_ideal.
double ImageError(const ImageModel& m, const TickSample& t, const frames::Pose& X_WT_ideal) {
  const camera::PinholeCamera cam(m.intrinsics);
  const frames::Pose X_CW = (t.camera_moves ? t.X_WC : m.X_WC).inverse();
  double sum = 0.0;
  for (size_t i = 0; i < 4; ++i) {
    camera::SphereImage img;
    if (camera::ProjectSphere(cam, X_CW * (X_WT_ideal * m.ee_corners_T[i]), m.sphere_radius_m, &img) !=
        camera::SphereStatus::kOk) {
      return std::numeric_limits<double>::infinity();
    }
    sum += (img.centre_centred_px - t.ee_image_px[i]).squaredNorm();
  }
  return std::sqrt(sum / 4.0);
}

/// What the steps of SpotFigures share: the run, its record, the spot and the thresholds derived from the bounds.
struct SpotRecord {
  const RunInfo& info;
  const std::vector<TickSample>& samples;
  int spot;
  double contact_f;  // a sample above this force is in contact [N]
  double band;       // the settled band's half-width about f_d [N]
  /// Tick k exists and names this spot.
  bool Mine(size_t k) const { return k < samples.size() && samples[k].current_spot == spot; }
};

/// Spot-wide figures (attempts, sutured, peaks, IK failures, holds, time to done) into *s; returns the attempts.
std::vector<Attempt> SpotWideFigures(const SpotRecord& r, report::SpotSummary* s) {
  const std::vector<TickSample>& samples = r.samples;
  const size_t n = samples.size();
  const std::uint32_t phase_servo = enums::Value(enums::TaskPhase::kServo);
  const std::uint32_t phase_hold = enums::Value(enums::TaskPhase::kHold);
  size_t first_named = kNone, done_at = kNone;
  double peak = 0.0, peak_t = 0.0;
  std::uint32_t ik_failures = 0, holds = 0;
  bool prev_hold = false;
  std::vector<Attempt> attempts;
  for (size_t k = 0; k < n; ++k) {
    const TickSample& t = samples[k];
    if (done_at == kNone && t.spot_status[static_cast<size_t>(r.spot)] == enums::Value(enums::SpotStatus::kDone)) {
      done_at = k;
    }
    if (!r.Mine(k)) {
      prev_hold = false;
      continue;
    }
    if (first_named == kNone) first_named = k;
    for (double f : t.normal_force_n) peak = std::max(peak, f);
    peak_t = std::max(peak_t, t.peak_tangential_force_n);
    if (t.ik_failure) ik_failures++;
    if (t.controller_holding && !prev_hold) holds++;
    prev_hold = t.controller_holding;
    const bool continues = k > 0 && r.Mine(k - 1) &&
                           (samples[k - 1].phase == phase_servo || samples[k - 1].phase == phase_hold);
    if (t.phase == phase_servo && !continues) {
      if (!attempts.empty()) attempts.back().end = k;
      Attempt a;
      a.begin = k;
      a.end = n;
      attempts.push_back(a);
    }
  }
  s->set_attempts(static_cast<std::uint32_t>(attempts.size()));
  s->set_sutured(done_at != kNone);
  s->set_peak_force_n(peak);
  s->set_peak_tangential_force_n(peak_t);
  s->set_ik_failures(ik_failures);
  s->set_holds(holds);
  if (first_named != kNone && done_at != kNone) {
    s->set_time_to_done_s(samples[done_at].sim_time_s - samples[first_named].sim_time_s);
  }
  return attempts;
}

/// Each attempt's first contact and contact end (into the attempts) and the bounces of all (into *s); returns the
/// judged attempt, the last one with a contact, or null.
const Attempt* ContactsAndBounces(const SpotRecord& r, std::vector<Attempt>* attempts, report::SpotSummary* s) {
  const std::vector<TickSample>& samples = r.samples;
  const std::uint32_t phase_retract = enums::Value(enums::TaskPhase::kRetract);
  std::uint32_t bounces = 0;
  const Attempt* judged = nullptr;
  for (Attempt& a : *attempts) {
    size_t k = a.begin;
    for (; k < a.end && r.Mine(k) && samples[k].phase != phase_retract && !a.contact.valid(); ++k) {
      const auto& f = samples[k].normal_force_n;
      for (size_t j = 0; j < f.size(); ++j) {
        if (f[j] > r.contact_f) {
          a.contact = {k, j};
          break;
        }
      }
    }
    if (!a.contact.valid()) continue;
    k = a.contact.k;
    while (k < a.end && r.Mine(k) && samples[k].phase != phase_retract) ++k;
    a.contact_end = k;
    int below = 0;
    for (size_t kk = a.contact.k; kk < a.contact_end; ++kk) {
      const auto& f = samples[kk].normal_force_n;
      for (size_t j = kk == a.contact.k ? a.contact.j : 0; j < f.size(); ++j) {
        if (f[j] < r.contact_f) {
          if (++below == r.info.bounds.bounce_samples + 1) bounces++;
        } else {
          below = 0;
        }
      }
    }
    judged = &a;
  }
  s->set_bounces(bounces);
  return judged;
}

/// The controller's normal estimates against the true inward normal: the camera's at the first contact, the
/// refined target at the contact's last tick; each only from that tick's own status about this spot.
void NormalEstimates(const SpotRecord& r, const Attempt& a, report::SpotSummary* s) {
  if (static_cast<size_t>(r.spot) >= r.info.X_WS.size()) return;
  const TickSample& c = r.samples[a.contact.k];
  const frames::Vec3 inward_W = r.info.X_WS[static_cast<size_t>(r.spot)].linear().col(2);
  auto about_spot = [&](const TickSample& t) { return t.control_reported && t.control_target_spot == r.spot; };
  if (about_spot(c)) s->set_normal_camera_error_deg(NormalErrorDeg(r.info.X_WR, c.normal_camera_R_reported, inward_W));
  const TickSample& last_contact = r.samples[a.contact_end - 1];
  if (about_spot(last_contact)) {
    s->set_normal_refined_error_deg(NormalErrorDeg(r.info.X_WR, last_contact.normal_target_R_reported, inward_W));
    if (s->normal_refined_error_deg() >= 0.0) s->set_normal_refined_samples(last_contact.normal_samples_reported);
  }
}

/// The first sample of the settled contact: the one after the contact's last sample outside the band, if its very
/// last sample is inside; invalid when it is not.
At SettleStart(const SpotRecord& r, const Attempt& a) {
  const std::vector<TickSample>& samples = r.samples;
  const double f_d = r.info.f_d_n;
  At last_out, last;
  for (size_t k = a.contact.k; k < a.contact_end; ++k) {
    const auto& f = samples[k].normal_force_n;
    for (size_t j = k == a.contact.k ? a.contact.j : 0; j < f.size(); ++j) {
      if (std::abs(f[j] - f_d) > r.band) last_out = {k, j};
      last = {k, j};
    }
  }
  At start;
  if (!(last_out.valid() && last_out.k == last.k && last_out.j == last.j)) {
    start = a.contact;
    if (last_out.valid()) {  // the sample after it (there is one: the last sample is inside the band)
      start = {last_out.k, last_out.j + 1};
      while (start.j >= samples[start.k].normal_force_n.size()) {  // on to the next tick with samples
        ++start.k;
        start.j = 0;
      }
    }
  }
  return start;
}

/// Force figures of the settled contact from `start` (settled time, mean |f - f_d|) into *s.
void SettledForce(const SpotRecord& r, const Attempt& a, At start, report::SpotSummary* s) {
  const std::vector<TickSample>& samples = r.samples;
  const double f_d = r.info.f_d_n;
  double sum = 0.0;
  size_t count = 0;
  for (size_t k = start.k; k < a.contact_end; ++k) {
    const auto& f = samples[k].normal_force_n;
    for (size_t j = k == start.k ? start.j : 0; j < f.size(); ++j) {
      sum += std::abs(f[j] - f_d);
      ++count;
    }
  }
  s->set_settled_s(static_cast<double>(count) * samples[start.k].step_s);
  s->set_mean_force_error_n(count > 0 ? sum / static_cast<double>(count) : 0.0);
}

/// Pose figures over the ticks whose state lies in the settled contact (from tick start_k): placement [mm] and
/// axis angle [deg], worst and mean, and the image error at the contact's last tick, into *s.
void SettledPose(const SpotRecord& r, const Attempt& a, size_t start_k, report::SpotSummary* s) {
  const std::vector<TickSample>& samples = r.samples;
  const RunInfo& info = r.info;
  double place_max = 0.0, place_sum = 0.0, axis_max = 0.0, axis_sum = 0.0;
  const frames::Pose* X_WS =
      static_cast<size_t>(r.spot) < info.X_WS.size() ? &info.X_WS[static_cast<size_t>(r.spot)] : nullptr;
  for (size_t k = start_k; k < a.contact_end; ++k) {
    const TickSample& t = samples[k];
    if (X_WS != nullptr) {
      const frames::Vec3 z = X_WS->linear().col(2);
      const frames::Vec3 d = t.tip_W - X_WS->translation();
      const double mm = 1e3 * (d - d.dot(z) * z).norm();
      place_max = std::max(place_max, mm);
      place_sum += mm;
    }
    const double deg = AngleDeg(t.tool_z_W, -t.contact_normal_W);
    axis_max = std::max(axis_max, deg);
    axis_sum += deg;
  }
  const double ticks = static_cast<double>(a.contact_end - start_k);
  s->set_placement_error_mm(place_max);
  s->set_placement_mean_mm(place_sum / ticks);
  s->set_axis_angle_deg(axis_max);
  s->set_axis_mean_deg(axis_sum / ticks);
  if (info.image && X_WS != nullptr) {
    // The tool exactly on the spot at the same insertion and with its own roll about the normal (the roll
    // is free for the task: the controller chooses it for the camera's view of the plate).
    const TickSample& end = samples[a.contact_end - 1];
    const frames::Vec3 x_S = X_WS->linear().col(0), z_S = X_WS->linear().col(2);
    const double roll = std::atan2(x_S.cross(end.tool_x_W).dot(z_S), x_S.dot(end.tool_x_W));
    const frames::Pose X_WT_ideal = *X_WS * Eigen::AngleAxisd(roll, frames::Vec3::UnitZ()) *
                                    Eigen::Translation3d(0.0, 0.0, end.penetration_m);
    s->set_image_error_px(ImageError(*info.image, end, X_WT_ideal));
  }
}

/// The judged attempt's contact: time to contact, normal estimates, settle time and, once settled, the settled
/// figures, into *s; returns whether the contact settled.
bool JudgedContact(const SpotRecord& r, const Attempt& a, report::SpotSummary* s) {
  const std::vector<TickSample>& samples = r.samples;
  const double t_contact = SampleTime(samples[a.contact.k], a.contact.j);
  s->set_time_to_contact_s(t_contact - samples[a.begin].sim_time_s);
  NormalEstimates(r, a, s);
  const At start = SettleStart(r, a);
  const TickSample& end = samples[a.contact_end - 1];
  const double t_end = end.sim_time_s + end.step_s;  // just after the contact's last sample
  bool settled = false;
  if (!start.valid()) {
    s->set_settle_s(t_end - t_contact);
  } else {
    settled = true;
    const double t_start = SampleTime(samples[start.k], start.j);
    s->set_settle_s(t_start - t_contact);
    SettledForce(r, a, start, s);
    SettledPose(r, a, start.k, s);
  }
  s->set_servo_error_px_reported(end.servo_error_px_reported);
  return settled;
}

/// The bar: each bound the spot's figures miss into failed_bounds, and meets_bar.
void JudgeBar(const RunInfo& info, bool contact, bool settled, report::SpotSummary* s) {
  const Bounds& b = info.bounds;
  const double f_d = info.f_d_n;
  auto fail = [&](const std::string& why) { s->add_failed_bounds(why); };
  if (!s->sutured()) fail("not sutured");
  if (!contact) {
    fail("no contact");
  } else if (!settled) {
    fail("not settled");
  }
  if (settled && s->settle_s() > b.settle_s) fail(Fmt("settle_s", s->settle_s(), ">", b.settle_s));
  if (s->mean_force_error_n() > b.mean_force_error_fraction * f_d) {
    fail(Fmt("mean_force_error_n", s->mean_force_error_n(), ">", b.mean_force_error_fraction * f_d));
  }
  if (s->peak_force_n() > b.peak_force_fraction * f_d) {
    fail(Fmt("peak_force_n", s->peak_force_n(), ">", b.peak_force_fraction * f_d));
  }
  if (s->bounces() > 0) fail(Fmt("bounces", s->bounces(), ">", 0));
  if (s->placement_error_mm() > b.placement_mm) {
    fail(Fmt("placement_error_mm", s->placement_error_mm(), ">", b.placement_mm));
  }
  if (s->axis_angle_deg() > b.axis_deg) fail(Fmt("axis_angle_deg", s->axis_angle_deg(), ">", b.axis_deg));
  s->set_meets_bar(s->failed_bounds_size() == 0);
}

report::SpotSummary SpotFigures(const RunInfo& info, const std::vector<TickSample>& samples, int spot) {
  report::SpotSummary s;
  s.set_spot(static_cast<std::uint32_t>(spot));
  s.set_normal_camera_error_deg(-1.0);  // absent until the judged attempt's statuses say otherwise
  s.set_normal_refined_error_deg(-1.0);
  s.set_normal_refined_samples(0);
  const Bounds& b = info.bounds;
  const double f_d = info.f_d_n;
  const SpotRecord r{info, samples, spot, std::max(b.bounce_force_fraction * f_d, b.min_contact_force_n),
                     b.settle_band_fraction * f_d};
  std::vector<Attempt> attempts = SpotWideFigures(r, &s);
  const Attempt* judged = ContactsAndBounces(r, &attempts, &s);
  const bool settled = judged != nullptr && JudgedContact(r, *judged, &s);
  s.set_settled(settled);
  JudgeBar(info, judged != nullptr, settled, &s);
  return s;
}

}  // namespace

report::RunSummary ComputeSummary(const RunInfo& info, const std::vector<TickSample>& samples) {
  report::RunSummary r;
  const int spots = static_cast<int>(info.X_WS.size());
  std::uint32_t sutured = 0, meeting = 0;
  for (int i = 0; i < spots; ++i) {
    *r.add_spots() = SpotFigures(info, samples, i);
    if (r.spots(i).sutured()) sutured++;
    if (r.spots(i).meets_bar()) meeting++;
  }
  // Every tick of the run judged once: distinct ticks of the record within the run's span.
  std::uint64_t judged = 0;
  bool ordered = true;
  for (size_t k = 0; k < samples.size(); ++k) {
    if (k > 0 && samples[k].tick <= samples[k - 1].tick) {
      ordered = false;
      continue;
    }
    if (samples[k].tick >= info.first_tick && samples[k].tick - info.first_tick < info.ticks_total) judged++;
  }
  r.set_first_tick(info.first_tick);
  r.set_ticks_total(info.ticks_total);
  r.set_ticks_judged(judged);
  if (!ordered) r.add_run_failed_bounds("ground-truth ticks out of order or repeated");
  if (judged != info.ticks_total || info.ticks_total == 0) {
    r.add_run_failed_bounds("ticks_judged " + std::to_string(judged) + " != ticks_total " +
                            std::to_string(info.ticks_total));
  }
  r.set_spots_total(static_cast<std::uint32_t>(spots));
  r.set_spots_sutured(sutured);
  r.set_spots_meeting_bar(meeting);
  r.set_desired_force_n(info.f_d_n);
  r.set_max_force_n(info.f_max_n);
  r.set_sim_time_s(samples.empty() ? 0.0 : samples.back().sim_time_s);
  r.set_all_met_bar(spots > 0 && meeting == static_cast<std::uint32_t>(spots) && r.run_failed_bounds_size() == 0);
  const Bounds& b = info.bounds;
  r.set_bound_settle_s(b.settle_s);
  r.set_bound_settle_band_fraction(b.settle_band_fraction);
  r.set_bound_mean_force_error_fraction(b.mean_force_error_fraction);
  r.set_bound_peak_force_fraction(b.peak_force_fraction);
  r.set_bound_placement_mm(b.placement_mm);
  r.set_bound_axis_deg(b.axis_deg);
  return r;
}

std::string FormatTable(const report::RunSummary& r) {
  std::ostringstream o;
  char line[1024];
  std::snprintf(line, sizeof line, "%-4s %-3s %3s %9s %8s %7s %6s %9s %3s %8s %8s %8s %9s %3s %4s  %s\n", "spot",
                "sut", "try", "contact_s", "settle_s", "done_s", "peak_N", "mean|e|_N", "bnc", "place_mm", "axis_deg",
                "image_px", "servo_px*", "ikf", "hold", "bar");
  o << line;
  for (const auto& s : r.spots()) {
    std::string bar = s.meets_bar() ? "ok" : "FAIL:";
    for (const auto& f : s.failed_bounds()) bar += " [" + f + "]";
    char settle[16];
    if (s.settled()) {
      std::snprintf(settle, sizeof settle, "%8.2f", s.settle_s());
    } else {
      std::snprintf(settle, sizeof settle, "%8s", "-");
    }
    std::snprintf(line, sizeof line,
                  "%-4u %-3s %3u %9.2f %s %7.2f %6.3f %9.4f %3u %8.3f %8.2f %8.2f %9.3f %3u %4u  %s\n", s.spot(),
                  s.sutured() ? "yes" : "no", s.attempts(), s.time_to_contact_s(), settle, s.time_to_done_s(),
                  s.peak_force_n(), s.mean_force_error_n(), s.bounces(), s.placement_error_mm(), s.axis_angle_deg(),
                  s.image_error_px(), s.servo_error_px_reported(), s.ik_failures(), s.holds(), bar.c_str());
    o << line;
  }
  std::snprintf(line, sizeof line,
                "sutured %u/%u, meeting the bar %u/%u; f_d %.3f N; ticks judged %llu/%llu; sim %.2f s, wall %.2f s, "
                "x%.1f real time\n",
                r.spots_sutured(), r.spots_total(), r.spots_meeting_bar(), r.spots_total(), r.desired_force_n(),
                static_cast<unsigned long long>(r.ticks_judged()), static_cast<unsigned long long>(r.ticks_total()),
                r.sim_time_s(), r.wall_time_s(), r.real_time_factor());
  o << line;
  for (const auto& f : r.run_failed_bounds()) o << "FAIL (run): " << f << "\n";
  o << "place_mm, axis_deg: worst over the settled contact; servo_px*: the controller's own figure (self-reported, "
       "no bound)\n";
  // The controller's normal estimates against the true inward normal (reported, no bound; "-": absent).
  o << "normal estimates to the true inward normal, deg (no bound; - absent):\n";
  std::snprintf(line, sizeof line, "%-4s %17s %20s %13s\n", "spot", "camera@contact", "refined@last_contact",
                "force_samples");
  o << line;
  auto deg = [](double v) {
    char b[32];
    if (v >= 0.0) {
      std::snprintf(b, sizeof b, "%.2f", v);
    } else {
      std::snprintf(b, sizeof b, "-");
    }
    return std::string(b);
  };
  for (const auto& s : r.spots()) {
    std::snprintf(line, sizeof line, "%-4u %17s %20s %13u\n", s.spot(), deg(s.normal_camera_error_deg()).c_str(),
                  deg(s.normal_refined_error_deg()).c_str(), s.normal_refined_samples());
    o << line;
  }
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
