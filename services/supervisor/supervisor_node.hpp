// hfv-supervisor: sequences the suturing task over DDS, persisting its progress (docs/METHOD.md §Task, §Tick, §Safety).
//
// Reads
//   hfv/clock               Clock           status   lockstep: one per tick n, the step trigger
//   hfv/control_status      ControlStatus   status   lockstep: status(n-1) is awaited before directive(n)
//                                                    (sim.lockstep_wall_timeout_s, then HOLD); realtime: latest,
//                                                    fresh within 3 control periods
//   PSM1/body/measured_cf   FilteredWrench  sensor   realtime only: latest, fresh and healthy, else HOLD
//                                                    (in lockstep the controller's status carries force health)
//   hfv/heartbeat           Heartbeat       status   every service's; one of sim, camera, force, controller, ik
//                                                    older than task.heartbeat_timeout_s (wall), or in FAULT:
//                                                    HOLD (HOLD_SERVICE_MISSING); a hold longer than
//                                                    task.hold_fault_s: FAULT
//   hfv/operator            OperatorCommand state    an operator's pause / resume / skip spot / abort (hfv-monitor
//                                                    pub): one per tick, journalled (OperatorCommand record) before
//                                                    its effect is published; ids up to the journal's largest are
//                                                    ignored (the topic is latched)
// Writes
//   hfv/directive           Directive       command  every tick: mode (HOME/SERVO/HOLD/RETRACT), target spot, jaw
//   hfv/landmark_colours    LandmarkColours state    every tick: pending / target / done / failed per spot
//   hfv/task_state          TaskState       state    on change (TRANSIENT_LOCAL: late joiners get the last one)
//   PSM1/operating_state    TaskState       state    the same, under its CRTK name
//   hfv/heartbeat           Heartbeat       status   "supervisor", every 250 ms wall and on a state change
// Journal: <journal dir>/journal.hfvj + snapshot.pb (common/journal, common/supervisor/sequencer.hpp).
// Safe output: directive mode HOLD with the current target and the last jaw value.
#pragma once

#include <hfv/msg/hfvPubSubTypes.h>

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "dds/endpoint.hpp"
#include "dds/participant.hpp"
#include "service/heartbeat.hpp"
#include "service/heartbeat_monitor.hpp"
#include "service/service.hpp"
#include "supervisor/sequencer.hpp"

namespace hfv::supervisor_service {

struct Options {
  std::string journal_dir = "out/journal";
  double startup_timeout_s = 60.0;  ///< lockstep: wait this long (wall) for the endpoints to match
  int inject_journal_errno = 0;     ///< test hook: != 0 makes a journal append fail (JournalWriter::InjectFailure)
  uint64_t inject_journal_after = 0;
};

/// The service's own flags from Startup's options.extra ("--journal DIR", "--startup-timeout-s S",
/// "--inject-journal-error ENOSPC|EIO:N" pairs). Throws std::invalid_argument on a bad value.
Options ParseOptions(const std::vector<std::string>& extra);

class Supervisor {
 public:
  /// Configure: parameters from the config, the journal (opened and replayed: a corrupt one throws here,
  /// before anything is published), the participant and endpoints. Throws on failure.
  Supervisor(const hfv::service::Startup& startup, Options options);
  ~Supervisor();

  /// Runs until SIGINT/SIGTERM. Returns the process exit code.
  int Run();

 private:
  bool AwaitMatches();
  int RunLockstep();
  int RunRealtime();
  /// Steps the task machine and publishes; publish_to_loop = false (the clock is gone) publishes only the task
  /// state and the heartbeat, not a directive or colours for a tick the sim may still be in.
  void StepAndPublish(uint64_t tick, int64_t stamp_ns, const hfv::supervisor::StepInput& in,
                      bool publish_to_loop = true);
  void PublishTask(uint64_t tick, int64_t stamp_ns, int64_t sim_time_ns);
  /// Lockstep, no clock tick for a while: HOLD once hfv-sim's heartbeat is missing or the wall timeout passed,
  /// FAULT once that lasted task.hold_fault_s of wall time (no sim time passes without the sim).
  void OnClockSilent(std::chrono::steady_clock::duration wall_timeout);
  void PublishHeartbeat(uint64_t tick, int64_t stamp_ns, bool force);
  /// Reads the heartbeats received so far; a missing critical service makes `in` unhealthy (HOLD).
  void CheckServices(hfv::supervisor::StepInput* in);
  /// Reads the heartbeats received so far and logs changes; true while a critical service is missing.
  bool PollServices();
  static hfv::supervisor::StatusSample ToSample(const hfv::msg::ControlStatus& s);
  /// Moves the next new operator request (if any) into `in`.
  void TakeOperatorRequest(hfv::supervisor::StepInput* in);

  hfv::service::Startup startup_;
  Options options_;
  hfv::supervisor::Params params_;
  std::unique_ptr<hfv::supervisor::Sequencer> sequencer_;
  std::unique_ptr<hfv::dds::Participant> participant_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::ClockPubSubType>> clock_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::ControlStatusPubSubType>> status_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::FilteredWrenchPubSubType>> wrench_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::HeartbeatPubSubType>> heartbeats_;
  std::unique_ptr<hfv::dds::Reader<hfv::msg::OperatorCommandPubSubType>> operator_;
  uint64_t last_operator_request_ = 0;  // the largest request id acted on (or journalled before a restart)
  std::string operator_origin_;         // of the request being stepped
  std::unique_ptr<hfv::service::HeartbeatMonitor> services_;  // made when the supervisor turns ACTIVE
  std::string missing_service_;                              // the one holding the task now, "" if none
  std::map<std::string, uint64_t> digests_;                  // config digest per critical service (its heartbeats)
  std::string mismatch_service_;  // a critical service running another config than this supervisor's, "" if none
  std::unique_ptr<hfv::dds::Writer<hfv::msg::DirectivePubSubType>> directive_;
  std::unique_ptr<hfv::dds::Writer<hfv::msg::LandmarkColoursPubSubType>> colours_;
  std::unique_ptr<hfv::dds::Writer<hfv::msg::TaskStatePubSubType>> task_state_;
  std::unique_ptr<hfv::dds::Writer<hfv::msg::TaskStatePubSubType>> operating_state_;
  std::unique_ptr<hfv::service::HeartbeatPublisher> heartbeat_;

  hfv::supervisor::StepOutput out_;
  hfv::msg::Directive directive_msg_;
  hfv::msg::LandmarkColours colours_msg_;
  hfv::msg::TaskState task_msg_;
  bool task_published_ = false;
  uint32_t service_state_;
  uint64_t ticks_ = 0;
  uint64_t status_timeouts_ = 0;  // heartbeat's deadline_misses: a control status late or stale
  bool status_seen_ = false;      // realtime: a stream that has not started yet is not late
  // The last clock tick (lockstep) and when it came; clock_lost_: the task was put on hold for its absence.
  bool clock_seen_ = false, clock_lost_ = false;
  uint64_t last_clock_tick_ = 0;
  int64_t last_sim_time_ns_ = 0;
  std::chrono::steady_clock::time_point last_clock_wall_{};
  std::chrono::steady_clock::time_point last_heartbeat_{};
  hfv::supervisor::Phase last_phase_ = hfv::supervisor::Phase::kInit;
};

}  // namespace hfv::supervisor_service
