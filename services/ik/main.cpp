// hfv-ik: see ik_node.hpp.
#include "entry.hpp"
#include "ik_node.hpp"
#include "service/service.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::ReadsOptional;
using hfv::service::Writes;
using hfv::service::WritesOptional;

const hfv::service::ServiceInfo kInfo{
    "hfv-ik", "inverse kinematics of the PSM: tool target pose -> joint command, limits and velocity caps",
    "Solver: ik.mode CONVERGE (scaled Newton + damped least squares to tolerance) or SINGLE_STEP (seed parity).\n"
    "Safe output: invalid/unreachable/not converged/stale -> the joints latched when the hold began.\n",
    /*realtime_loop=*/true,
    hfv::service::DeclarePorts({
        Reads(topics::kServoCp, "target X_RT in R; valid=false asks for a hold; one writer"),
        Reads(topics::kMeasuredJs, "lockstep: the initial guess of each solve"),
        ReadsOptional(topics::kJointStateTick, "realtime: the same, once a tick"),
        Reads(topics::kDirective, "the jaw opening to command; one writer"),
        ReadsOptional(topics::kOperator, "clear-commander only"),
        Writes(topics::kServoJp, "the joint targets, header tick of the pose solved"),
        WritesOptional(topics::kIkStatus, "converged, iterations, residual, hold reason"),
    }),
    /*rt_priority_raise=*/hfv::service::kImagePathRaise};

}  // namespace

int hfv::services::IkMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::ik_service::IkNode node(startup);
    return node.Run();
  });
}
