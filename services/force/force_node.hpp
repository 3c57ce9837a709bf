// hfv-force: the F/T sensor chain as a service (docs/ARCHITECTURE.md). One component class; main.cpp only wires it to
// service::Main.
//
// Inputs and outputs (QoS classes of configs/dds/hfv_profiles.xml, profile "<clock>.<class>"):
//   reads  PSM1/raw_cf            RawWrench       sensor  the TRUE contact wrench of one tick, in S, at the physics
//                                                         rate (hfv-sim); up to 64 samples per message
//   reads  hfv/force_tare         ForceTare       state   tare requests (supervisor, tools)
//   writes PSM1/body/measured_cf  FilteredWrench  sensor  frame "S": sensor model + conditioning (common/force),
//                                                         health_flags (kForceHealth*), healthy, in_contact
//   writes hfv/heartbeat          Heartbeat       status  service "force": STARTING until ready, then ACTIVE;
//                                                         HOLD (HOLD_STALE_INPUT) while the input is stale
// Per raw message: every sample in order through SensorModel and Conditioner, then one FilteredWrench with the
// message's header tick and the time of its last sample (docs/METHOD.md §Tick: the controller combines the inputs
// of a tick).
//
// lockstep: before it reports ready (heartbeat ACTIVE) it waits, with a wall-clock timeout, until the raw-wrench
//   reader has a matched writer and the measured_cf writer a matched reader. Staleness is judged in sim time (a
//   gap between samples longer than force_sensor.stale_timeout_s), never by the wall clock. A tare request
//   stamped tick k starts with the first message of a tick > k (deterministic when it arrives before that
//   tick's raw wrench, which the supervisor -> controller -> ik -> sim chain makes the normal case).
// realtime: no handshake. When the next raw message is late by more than stale_timeout_s (beyond the time the
//   previous message covered), it publishes the last filtered value flagged stale (unhealthy) every
//   stale_timeout_s until input resumes, rather than going silent. Tare requests apply at once. Its own loop waits
//   for the next message only until that deadline (1 to 100 ms), hence not service::RunComponent
//   (docs/ARCHITECTURE.md, "The force service").
//
// Safe output: the published wrench is always finite (a NaN reading never enters the filter); a consumer must
// not use it unless healthy is true.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "force/force_chain.hpp"
#include "service/heartbeat.hpp"
#include "service/service.hpp"

namespace hfv::force_service {

/// --help text and name.
hfv::service::ServiceInfo Info();

/// Service-specific flags: "--startup-timeout SECONDS" (lockstep handshake, default 120).
const std::vector<std::string>& ExtraFlags();

class ForceService {
 public:
  /// Configure: parameters from the validated config (ConfigError naming the file and field), the participant
  /// and every endpoint (DdsError). Flags: see ExtraFlags (std::invalid_argument on a bad value).
  explicit ForceService(const hfv::service::Startup& startup);
  ~ForceService();

  /// Runs until SIGINT/SIGTERM (returns 0) or a failure at start (returns 1, message on stderr).
  int Run();

 private:
  bool AwaitPeers();
  void RunLockstep();
  void RunRealtime();
  void Process(const hfv::msg::RawWrench& raw);
  void ApplyTares(bool lockstep, uint64_t tick);
  void Publish(const hfv::force::ConditionedWrench& w, uint64_t tick, int64_t stamp_ns);
  void LogHealthChange(uint32_t flags, uint64_t tick);
  void Beat();

  hfv::service::Startup startup_;
  std::chrono::milliseconds startup_timeout_{120000};
  bool lockstep_ = true;
  hfv::force::ForceChainParams params_;
  hfv::force::ForceChain chain_;
  std::unique_ptr<hfv::dds::Participant> participant_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::RawWrenchPubSubType>> raw_reader_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::ForceTarePubSubType>> tare_reader_;
  std::unique_ptr<hfv::dds::Writer<hfv::msg::FilteredWrenchPubSubType>> writer_;
  std::unique_ptr<hfv::service::HeartbeatPublisher> heartbeat_;

  // Step state (preallocated: the loop allocates nothing per message).
  hfv::msg::RawWrench raw_;
  hfv::msg::FilteredWrench out_;
  static constexpr int kMaxPendingTares = 8;
  hfv::msg::ForceTare pending_[kMaxPendingTares];
  int pending_count_ = 0;
  bool have_request_id_ = false;
  uint64_t last_request_id_ = 0;
  uint64_t tares_requested_ = 0;
  uint64_t last_tares_completed_ = 0;
  uint32_t last_health_flags_ = 0;   // logged when they change
  uint64_t health_changes_ = 0;

  uint32_t state_;
  uint32_t hold_reason_;
  uint64_t ticks_ = 0;
  uint64_t last_tick_ = 0;
  int64_t last_stamp_ns_ = 0;
  bool have_tick_ = false;
  uint64_t out_of_order_ = 0;
};

}  // namespace hfv::force_service
