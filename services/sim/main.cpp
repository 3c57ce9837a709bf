// hfv-sim: the Bullet dVRK world (PSM, skin, endoscope camera, contact wrench) and the clock.
#include "entry.hpp"
#include <cstdlib>
#include <sstream>
#include <string>

#include "service/service.hpp"
#include "sim/sim_node.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::ReadsOptional;
using hfv::service::WritesOptional;

// The sim's start gate waits for the peers of the services named by --await (sim_node.cpp), so no port is a
// ready check of its own.
const hfv::service::ServiceInfo kInfo{
    "hfv-sim",
    "the simulated world: Bullet PSM multibody, compliant skin, endoscope camera, contact wrench; owns the clock",
    "lockstep: publishes state(n) (its image with the landmark colours of tick n-1, waited for when a supervisor\n"
    "        is matched), waits for the joint command of tick n, applies it over the tick's physics steps; no\n"
    "        colours and command within sim.lockstep_wall_timeout_s: advances without one (watchdog hold).\n"
    "        The ECM: while an ECM/servo_jp writer is matched, its command of tick n is waited for the same way and\n"
    "        moves the ECM (kinematic, at its velocity caps); with none the ECM holds ecm.joint_positions.\n"
    "realtime: physics and joint state at 1 kHz, image at camera.rate_hz, the newest command wins.\n"
    "Safe output: no usable command for sim.watchdog_s -> holds the pose latched when the hold began;\n"
    "non-finite or out-of-limit commands are rejected (or clamped, by config) and counted in hfv/sim_status;\n"
    "the ECM's through a guard of its own (its counts in the log at exit), its watchdog armed by its first command.\n"
    "Extra flags:\n"
    "  --await LIST      lockstep: comma-separated service names whose heartbeat must be up before tick 0\n"
    "  --max-ticks N     stop after N ticks (default: run until SIGINT/SIGTERM)\n"
    "  --images on|off   publish camera images (default on)\n",
    /*realtime_loop=*/true,
    hfv::service::DeclarePorts({
        ReadsOptional(topics::kServoJp, "joint targets for the end of the tick; one commander"),
        ReadsOptional(topics::kLandmarkColours, "colour of each skin quartet"),
        ReadsOptional(topics::kOperator, "clear-commander only"),
        ReadsOptional(topics::kHeartbeat, "lockstep start gate only (--await)"),
        ReadsOptional(topics::kEcmServoJp, "the ECM's joint targets for the end of the tick; one commander"),
        WritesOptional(topics::kClock),
        WritesOptional(topics::kMeasuredJs, "lockstep: once a tick; realtime: every 1 kHz step"),
        WritesOptional(topics::kJointStateTick, "realtime only: PSM1/measured_js once a tick"),
        WritesOptional(topics::kMeasuredCp, "X_RT"),
        WritesOptional(topics::kRawWrench, "the tick's true 1 kHz contact wrench in S"),
        WritesOptional(topics::kImage, "RGB8, zero-copy loans"),
        WritesOptional(topics::kGroundTruth),
        WritesOptional(topics::kSimStatus),
        WritesOptional(topics::kEcmMeasuredJs),
        WritesOptional(topics::kEcmMeasuredCp, "X_EC, the camera in the ECM base"),
    })};

}  // namespace

int hfv::services::SimMain(int argc, char** argv) {
  return hfv::service::Main(
      argc, argv, kInfo, {"--await", "--max-ticks", "--images"}, [](const hfv::service::Startup& startup) {
        hfv::sim::SimRunOptions options;
        for (size_t i = 0; i + 1 < startup.options.extra.size(); i += 2) {
          const std::string& key = startup.options.extra[i];
          const std::string& value = startup.options.extra[i + 1];
          if (key == "--await") {
            std::stringstream ss(value);
            std::string name;
            while (std::getline(ss, name, ',')) {
              if (!name.empty()) options.await_services.push_back(name);
            }
          } else if (key == "--max-ticks") {
            char* end = nullptr;
            const long long n = std::strtoll(value.c_str(), &end, 10);
            if (end == value.c_str() || *end != '\0' || n < 0) {
              throw std::invalid_argument("--max-ticks '" + value + "': expected a number >= 0");
            }
            options.max_ticks = n;
          } else if (key == "--images") {
            if (value != "on" && value != "off") throw std::invalid_argument("--images '" + value + "': expected on or off");
            options.publish_images = value == "on";
          }
        }
        return hfv::sim::RunSim(startup, options);
      });
}
