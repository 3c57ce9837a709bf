// hfv-supervisor: parses the command line, loads the config, opens the journal, runs until SIGINT/SIGTERM.
#include "entry.hpp"
#include "service/service.hpp"
#include "supervisor_node.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::ReadsOptional;
using hfv::service::Writes;
using hfv::service::WritesOptional;

const hfv::service::ServiceInfo kInfo{
    "hfv-supervisor",
    "sequences the suturing task (home, servo, contact dwell, stitch, retract per spot), journals its progress "
    "and resumes from it",
    "Service flags:\n"
    "  --journal DIR            journal directory (default out/journal, relative to the working directory;\n"
    "                           created if missing): journal.hfvj (append-only, CRC-framed, fsync'd records)\n"
    "                           and snapshot.pb. Use a new directory for a new run; an existing one resumes.\n"
    "  --startup-timeout-s S    lockstep: wall time to wait for the endpoints to match (default 60)\n"
    "  --inject-journal-error ENOSPC|EIO:N   fault injection (tests): the journal append after N more fails with\n"
    "                           that errno, half its record written (the task goes to FAULT, the arm held)\n"
    "  One supervisor per journal: a second one on the same directory exits 1 naming the holder's pid.\n"
    "\n"
    "States: INIT -> HOME -> SELECT -> SERVO -> CONTACT_DWELL -> STITCH -> RETRACT -> HOME ... -> DONE,\n"
    "        HOLD (inputs missing or unhealthy, controller holding, a critical service's heartbeat missing,\n"
    "        start-up, resume check), FAULT (a hold longer than task.hold_fault_s, home/retract timeouts).\n"
    "  Critical services: sim, camera, force, controller, ik; missing = no hfv/heartbeat for\n"
    "  task.heartbeat_timeout_s of wall time, never heard from, or in FAULT/STOPPING.\n"
    "  A spot is aborted (retract, then retry up to task.max_retries, else failed) when the force exceeds\n"
    "  task.f_max_n or is predicted to within task.force_guard_lookahead_s, or after task.servo_timeout_s.\n"
    "  A restart holds, then resumes at the next unfinished spot; a spot whose stitch was started but not\n"
    "  confirmed is re-checked (contact, force, servo error) and confirmed without a second jaw cycle, or retried.\n"
    "\n"
    "Lockstep: directive(n) and colours(n) for clock tick n from control status(n-1); tick 0 and the first tick\n"
    "  after a start use the initial state. Heartbeat SERVICE_STARTING until clock, control status and directive\n"
    "  have matched, SERVICE_ACTIVE after. Realtime: at the control rate on the latest fresh inputs.\n"
    "Safe output: directive MODE_HOLD.",
    /*realtime_loop=*/false,
    hfv::service::DeclarePorts({
        Reads(topics::kClock, "the tick"),
        Reads(topics::kControlStatus, "the controller's outcome of the tick before"),
        ReadsOptional(topics::kMeasuredCf, "realtime only: the force abort"),
        ReadsOptional(topics::kHeartbeat, "which services are alive, their configs"),
        ReadsOptional(topics::kOperator, "pause, resume, skip spot, abort"),
        Writes(topics::kDirective, "every tick"),
        WritesOptional(topics::kLandmarkColours, "every tick"),
        WritesOptional(topics::kTaskState, "on change, latched"),
        WritesOptional(topics::kOperatingState, "on change, latched"),
    })};

}  // namespace

int hfv::services::SupervisorMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {"--journal", "--startup-timeout-s", "--inject-journal-error"},
                            [](const hfv::service::Startup& startup) {
                              hfv::supervisor_service::Supervisor supervisor(
                                  startup, hfv::supervisor_service::ParseOptions(startup.options.extra));
                              return supervisor.Run();
                            });
}
