// hfv-evaluate: see evaluate_node.hpp.
#include "entry.hpp"
#include <string>

#include "evaluate_node.hpp"
#include "service/service.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::WritesOptional;

const hfv::service::ServiceInfo kInfo{
    "hfv-evaluate",
    "the judge: grades a suturing run against the bar from ground truth on the true surface, writes summary.json",
    "Files:  <out>/summary.json, and the per-spot table on stdout.\n"
    "Every figure of the bar comes from ground truth; the controller's servo error is reported beside it as\n"
    "servo_error_px_reported (self-reported, no bound), and its estimates of the spot's normal against the true\n"
    "one as normal_camera_error_deg / normal_refined_error_deg (no bound; -1: no contact, or no controller\n"
    "status of that tick about the spot). ticks_judged must equal ticks_total.\n"
    "Extra flags:\n"
    "  --out DIR             where summary.json goes (created; default .)\n"
    "  --max-sim-time S      give up after S seconds of sim time (default 600)\n"
    "  --scenario NAME       recorded in the summary (default: default)\n"
    "Exit: 0 all spots sutured and meeting the bar and every tick judged, 3 otherwise, 1 start-up error.\n",
    /*realtime_loop=*/false,
    hfv::service::DeclarePorts({
        Reads(topics::kGroundTruth, "the true tip pose, contact wrench and spot normals: every figure of the bar"),
        Reads(topics::kClock, "the sim time of each tick"),
        Reads(topics::kTaskState, "the phase and spot of each tick"),
        Reads(topics::kControlStatus, "servo error, holds and normal estimates, reported beside the bar"),
        Reads(topics::kIkStatus, "holds"),
        WritesOptional(topics::kHeartbeat, "service \"evaluate\"; its tick: every ground-truth sample up to it"),
    })};

}  // namespace

int hfv::services::EvaluateMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {"--out", "--max-sim-time", "--scenario"},
                            [](const hfv::service::Startup& startup) {
                              std::string out = ".", scenario = "default";
                              double max_sim = 600.0;
                              for (size_t i = 0; i + 1 < startup.options.extra.size(); i += 2) {
                                const std::string& k = startup.options.extra[i];
                                const std::string& v = startup.options.extra[i + 1];
                                if (k == "--out") out = v;
                                if (k == "--scenario") scenario = v;
                                if (k == "--max-sim-time") max_sim = std::stod(v);
                              }
                              hfv::evaluate_service::Evaluator e(startup, out, max_sim, scenario);
                              return e.Run();
                            });
}
