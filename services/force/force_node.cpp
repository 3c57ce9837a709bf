#include "force_node.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

#include "config/config.hpp"
#include "dds/header.hpp"
#include "dds/topics.hpp"
#include "model/force_params.hpp"
#include "service/log.hpp"

namespace hfv::force_service {
namespace {

namespace msg = hfv::msg;
namespace health = hfv::force::health;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

static_assert(health::kNaN == msg::kForceHealthNaN && health::kStuck == msg::kForceHealthStuck &&
                  health::kSpike == msg::kForceHealthSpike && health::kSaturated == msg::kForceHealthSaturated &&
                  health::kStale == msg::kForceHealthStale && health::kNotTared == msg::kForceHealthNotTared,
              "common/force health bits must equal idl/hfv.idl's kForceHealth*");

constexpr const char* kName = "hfv-force";

hfv::force::ForceChainParams MakeParams(const hfv::service::Startup& s) {
  try {
    return hfv::model::MakeForceChainParams(s.config);
  } catch (const hfv::config::ConfigError& e) {
    throw hfv::config::ConfigError(s.options.config_path, e.Issues());
  }
}

milliseconds StartupTimeout(const hfv::service::CommonOptions& o) {
  for (size_t i = 0; i + 1 < o.extra.size(); i += 2) {
    if (o.extra[i] != "--startup-timeout") continue;
    char* end = nullptr;
    const double s = std::strtod(o.extra[i + 1].c_str(), &end);
    if (end == o.extra[i + 1].c_str() || *end != '\0' || !std::isfinite(s) || s <= 0 || s > 3600) {
      throw std::invalid_argument("--startup-timeout '" + o.extra[i + 1] + "': expected seconds in (0, 3600]");
    }
    return milliseconds(static_cast<int64_t>(s * 1000));
  }
  return milliseconds(120000);
}

int64_t Ns(Clock::duration d) { return std::chrono::duration_cast<std::chrono::nanoseconds>(d).count(); }

bool ValidRaw(const msg::RawWrench& m) {
  return m.count() <= msg::kMaxWrenchSamples && std::isfinite(m.sample_period_s()) && m.sample_period_s() > 0 &&
         m.sample_period_s() < 1;
}

}  // namespace

hfv::service::ServiceInfo Info() {
  hfv::service::ServiceInfo info;
  info.realtime_loop = true;
  info.name = kName;
  info.summary = "F/T sensor model and conditioning: true contact wrench in, filtered wrench with health out";
  namespace topics = hfv::dds::topics;
  info.ports = hfv::service::DeclarePorts({
      hfv::service::Reads(topics::kRawWrench, "the true contact wrench of a tick in S (hfv-sim)"),
      hfv::service::ReadsOptional(topics::kForceTare, "tare requests (a new request_id starts a tare)"),
      hfv::service::Writes(topics::kMeasuredCf, "frame S, one per raw message, same tick: the sensor\n"
                                                "        model, then tare, 2nd-order low-pass, health, contact"),
      hfv::service::WritesOptional(topics::kHeartbeat, "service \"force\""),
  });
  info.description =
      "\nThe config's force_sensor section sets the sensor and the filter, sim.random_seed the noise,\n"
      "task.f_d_n and controller.contact_threshold_* the contact flag.\n"
      "lockstep: waits (--startup-timeout SECONDS, default 120) for a writer of PSM1/raw_cf and a reader of\n"
      "  PSM1/body/measured_cf before its heartbeat turns ACTIVE; staleness is judged in sim time.\n"
      "realtime: when raw input stops it keeps publishing the last value flagged stale (unhealthy).\n"
      "health_flags: 1 NaN/Inf, 2 stuck, 4 spike, 8 saturated, 16 stale, 32 not tared; healthy = no flag.";
  return info;
}

const std::vector<std::string>& ExtraFlags() {
  static const std::vector<std::string> flags{"--startup-timeout"};
  return flags;
}

ForceService::ForceService(const hfv::service::Startup& startup)
    : startup_(startup),
      startup_timeout_(StartupTimeout(startup.options)),
      lockstep_(startup.clock_mode != "realtime"),
      params_(MakeParams(startup)),
      chain_(params_),
      state_(msg::SERVICE_STARTING),
      hold_reason_(msg::HOLD_STARTUP) {
  participant_ = std::make_unique<hfv::dds::Participant>(hfv::service::ParticipantOptionsFor(startup, "hfv-force"));
  auto& p = *participant_;
  raw_reader_ = std::make_unique<hfv::dds::Reader<msg::RawWrenchPubSubType>>(
      p, hfv::dds::topics::kRawWrench, 64, ValidRaw);
  tare_reader_ = std::make_unique<hfv::dds::Reader<msg::ForceTarePubSubType>>(
      p, hfv::dds::topics::kForceTare, 16);
  writer_ = std::make_unique<hfv::dds::Writer<msg::FilteredWrenchPubSubType>>(
      p, hfv::dds::topics::kMeasuredCf);
  heartbeat_ = std::make_unique<hfv::service::HeartbeatPublisher>(p, "force");
}

ForceService::~ForceService() = default;

void ForceService::Beat() {
  // HeartbeatPublisher sends it at once when the state or a counter changed, else at most every 100 ms.
  const uint64_t bad = raw_reader_->BadSamples() + tare_reader_->BadSamples() +
                       chain_.conditioner().non_finite_readings();
  heartbeat_->Publish(last_tick_, last_stamp_ns_, state_, hold_reason_, ticks_, bad,
                      raw_reader_->counters().deadline_misses.load(), 0);
}

void ForceService::Publish(const hfv::force::ConditionedWrench& w, uint64_t tick, int64_t stamp_ns) {
  hfv::dds::Stamp(out_, tick, stamp_ns, "S");
  for (int i = 0; i < 3; ++i) {
    out_.force_n()[i] = w.wrench[i];
    out_.torque_nm()[i] = w.wrench[3 + i];
    out_.bias_force_n()[i] = w.bias[i];
  }
  out_.health_flags(w.health_flags);
  out_.healthy(w.healthy);
  out_.in_contact(w.in_contact);
  out_.samples(w.samples);
  writer_->Write(out_);
  ++ticks_;
  const bool stale = (w.health_flags & health::kStale) != 0;
  const uint32_t state = stale ? msg::SERVICE_HOLD : msg::SERVICE_ACTIVE;
  const uint32_t reason = stale ? msg::HOLD_STALE_INPUT : msg::HOLD_NONE;
  state_ = state;
  hold_reason_ = reason;
  LogHealthChange(w.health_flags, tick);
  if (chain_.conditioner().tares_completed() != last_tares_completed_) {
    last_tares_completed_ = chain_.conditioner().tares_completed();
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: tared at tick %llu: bias f = (%.4f, %.4f, %.4f) N, t = (%.5f, %.5f, %.5f) N m\n", kName,
                static_cast<unsigned long long>(tick), w.bias[0], w.bias[1], w.bias[2], w.bias[3], w.bias[4],
                w.bias[5]);
    std::fflush(stdout);
  }
  Beat();
}

void ForceService::LogHealthChange(uint32_t flags, uint64_t tick) {
  if (flags == last_health_flags_) return;
  last_health_flags_ = flags;
  // A flapping reading (a spike fault, a noisy stall) would flood the log: the first 20 changes, then every 100th.
  if (health_changes_++ >= 20 && health_changes_ % 100 != 0) return;
  static constexpr std::pair<uint32_t, const char*> kNames[] = {
      {health::kNaN, "NaN"},           {health::kStuck, "stuck"}, {health::kSpike, "spike"},
      {health::kSaturated, "saturated"}, {health::kStale, "stale"}, {health::kNotTared, "not tared"}};
  std::string names;
  for (const auto& [bit, name] : kNames) {
    if ((flags & bit) != 0) names += std::string(names.empty() ? "" : ", ") + name;
  }
  if (flags == 0) {
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: tick %llu: the wrench is healthy\n", kName,
                       static_cast<unsigned long long>(tick));
  } else {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "%s: tick %llu: the wrench is unhealthy (health_flags %u: %s)\n",
                       kName, static_cast<unsigned long long>(tick), flags, names.c_str());
  }
  std::fflush(stdout);
}

void ForceService::ApplyTares(bool lockstep, uint64_t tick) {
  while (pending_count_ < kMaxPendingTares && tare_reader_->Pop(pending_[pending_count_])) ++pending_count_;
  int keep = 0;
  for (int i = 0; i < pending_count_; ++i) {
    const msg::ForceTare& t = pending_[i];
    if (lockstep && t.header().tick() >= tick) {
      pending_[keep++] = t;
      continue;
    }
    if (have_request_id_ && t.request_id() == last_request_id_) continue;
    have_request_id_ = true;
    last_request_id_ = t.request_id();
    ++tares_requested_;
    chain_.RequestTare();
    hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: tare request %llu (stamped tick %llu) starts at tick %llu\n", kName,
                static_cast<unsigned long long>(t.request_id()), static_cast<unsigned long long>(t.header().tick()),
                static_cast<unsigned long long>(tick));
    std::fflush(stdout);
  }
  pending_count_ = keep;
}

void ForceService::Process(const msg::RawWrench& raw) {
  const uint64_t tick = raw.header().tick();
  if (lockstep_) hfv::service::SetLogSimTime(raw.header().stamp_ns());  // sim time in lockstep
  if (lockstep_ && have_tick_ && tick != last_tick_ + 1 && out_of_order_++ < 5) {
    hfv::service::Logf(hfv::service::LogLevel::kWarn, "%s: raw wrench of tick %llu after tick %llu (expected %llu)\n", kName,
                 static_cast<unsigned long long>(tick), static_cast<unsigned long long>(last_tick_),
                 static_cast<unsigned long long>(last_tick_ + 1));
  }
  const uint32_t n = raw.count();
  const int64_t period_ns = std::llround(raw.sample_period_s() * 1e9);
  for (uint32_t i = 0; i < n; ++i) {
    const auto& s = raw.samples()[i];
    hfv::force::Wrench w;
    w << s.force_n()[0], s.force_n()[1], s.force_n()[2], s.torque_nm()[0], s.torque_nm()[1], s.torque_nm()[2];
    chain_.PushTrue(w, raw.first_sample_ns() + static_cast<int64_t>(i) * period_ns);
  }
  const int64_t now_ns =
      n > 0 ? raw.first_sample_ns() + static_cast<int64_t>(n - 1) * period_ns : raw.header().stamp_ns();
  have_tick_ = true;
  last_tick_ = tick;
  last_stamp_ns_ = raw.header().stamp_ns();
  Publish(chain_.Report(now_ns), tick, last_stamp_ns_);
}

bool ForceService::AwaitPeers() {
  const auto start = Clock::now();
  auto next_print = start + std::chrono::seconds(2);
  while (!hfv::service::StopRequested()) {
    const bool raw_ok = raw_reader_->counters().matched.load() >= 1;
    const bool out_ok = writer_->counters().matched.load() >= 1;
    if (raw_ok && out_ok) return true;
    const auto now = Clock::now();
    if (now >= next_print || now - start > startup_timeout_) {
      std::string what;
      if (!raw_ok) what += std::string(" a writer of ") + hfv::dds::topics::kRawWrench + " (hfv-sim);";
      if (!out_ok) what += std::string(" a reader of ") + hfv::dds::topics::kMeasuredCf + " (hfv-controller);";
      if (now - start > startup_timeout_) {
        hfv::service::Logf(hfv::service::LogLevel::kError, "%s: gave up after %.0f s waiting for:%s\n", kName,
                     std::chrono::duration<double>(startup_timeout_).count(), what.c_str());
        return false;
      }
      hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: lockstep start-up, waiting for:%s\n", kName, what.c_str());
      std::fflush(stdout);
      next_print = now + std::chrono::seconds(5);
    }
    Beat();
    raw_reader_->WaitForMatched(1, milliseconds(20));
    writer_->WaitForMatched(1, milliseconds(20));
  }
  return false;
}

void ForceService::RunLockstep() {
  while (!hfv::service::StopRequested()) {
    if (raw_reader_->PopWait(raw_, milliseconds(50))) {
      ApplyTares(true, raw_.header().tick());
      Process(raw_);
    } else {
      ApplyTares(true, have_tick_ ? last_tick_ + 1 : 0);
    }
    Beat();
  }
}

void ForceService::RunRealtime() {
  const auto stale = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(params_.conditioner.stale_timeout_s));
  auto last_rx = Clock::now();
  auto deadline = last_rx + stale;
  int64_t last_sample_ns = 0;
  bool have_rx = false;
  while (!hfv::service::StopRequested()) {
    const auto now = Clock::now();
    const auto wait = std::min<Clock::duration>(std::max<Clock::duration>(deadline - now, milliseconds(1)),
                                                milliseconds(100));
    if (raw_reader_->PopWait(raw_, std::chrono::duration_cast<milliseconds>(wait) + milliseconds(0))) {
      ApplyTares(false, raw_.header().tick());
      Process(raw_);
      last_rx = Clock::now();
      have_rx = true;
      const uint32_t n = raw_.count();
      const int64_t period_ns = std::llround(raw_.sample_period_s() * 1e9);
      last_sample_ns = n > 0 ? raw_.first_sample_ns() + static_cast<int64_t>(n - 1) * period_ns : last_sample_ns;
      // The next message covers about as long as this one did: late beyond that plus the timeout is stale.
      deadline = last_rx + std::chrono::nanoseconds(static_cast<int64_t>(n) * period_ns) + stale;
    } else if (Clock::now() >= deadline) {
      ApplyTares(false, last_tick_);
      const auto t = Clock::now();
      const int64_t now_ns = have_rx ? last_sample_ns + Ns(t - last_rx) : 0;
      Publish(chain_.Report(now_ns), last_tick_, have_rx ? last_stamp_ns_ + Ns(t - last_rx) : 0);
      deadline = t + stale;
    }
    Beat();
  }
}

int ForceService::Run() {
  Beat();
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: %s, domain %d, %s -> %s; sensor %.0f Hz, filter %.1f Hz zeta %.3f, tare %.3f s\n", kName,
              startup_.clock_mode.c_str(), startup_.domain_id, hfv::dds::topics::kRawWrench.name,
              hfv::dds::topics::kMeasuredCf.name, params_.sensor.rate_hz, params_.conditioner.filter_cutoff_hz,
              params_.conditioner.filter_damping_ratio, params_.conditioner.tare_window_s);
  std::fflush(stdout);
  if (lockstep_ && !AwaitPeers()) {
    if (hfv::service::StopRequested()) return 0;
    state_ = msg::SERVICE_FAULT;
    Beat();
    return 1;
  }
  state_ = msg::SERVICE_ACTIVE;
  hold_reason_ = msg::HOLD_NONE;
  Beat();
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: ready\n", kName);
  std::fflush(stdout);
  if (lockstep_) {
    RunLockstep();
  } else {
    RunRealtime();
  }
  state_ = msg::SERVICE_STOPPING;
  Beat();
  hfv::service::Logf(hfv::service::LogLevel::kInfo, "%s: stopping after %llu outputs (%llu non-finite readings, %llu spikes, %llu bad messages)\n", kName,
              static_cast<unsigned long long>(ticks_),
              static_cast<unsigned long long>(chain_.conditioner().non_finite_readings()),
              static_cast<unsigned long long>(chain_.conditioner().spike_readings()),
              static_cast<unsigned long long>(raw_reader_->BadSamples()));
  return 0;
}

}  // namespace hfv::force_service
