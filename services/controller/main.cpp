// hfv-controller: see controller_node.hpp.
#include "entry.hpp"
#include "controller_node.hpp"
#include "service/service.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::ReadsOptional;
using hfv::service::Writes;
using hfv::service::WritesOptional;

const hfv::service::ServiceInfo kInfo{
    "hfv-controller",
    "hybrid force-vision law (servo), home law, retract and hold: tool target pose in the RCM frame",
    "Law: docs/METHOD.md §Law (s* = s_d - L Ad(X_CS) d_S, xi_T = Ad(X_TC)(-L^+ e), step = K_T xi_T, limited), gains,\n"
    "compliance, force mode and depth choice from the config's controller section.\n"
    "Safe output: invalid features or spot target, unhealthy force, stale or non-finite input -> hold.\n",
    /*realtime_loop=*/true,
    hfv::service::DeclarePorts({
        Reads(topics::kMeasuredJs, "lockstep: the joints, for the RCM-frame pose and the Jacobian"),
        ReadsOptional(topics::kJointStateTick, "realtime: the same, once a tick"),
        Reads(topics::kFeatures, "the 4 image points (px), their depths and validity"),
        Reads(topics::kSpotTargets, "the target spot's quartet and frame estimate"),
        Reads(topics::kMeasuredCf, "the filtered wrench and its health"),
        Reads(topics::kDirective, "mode HOME/SERVO/RETRACT/HOLD and spot; one writer"),
        ReadsOptional(topics::kOperator, "clear-commander only"),
        ReadsOptional(topics::kEcmMeasuredCp, "a moving endoscope only (ecm_view): the camera pose of each tick"),
        Writes(topics::kServoCp, "X_RT target; valid=false while holding"),
        WritesOptional(topics::kControlStatus, "servo error px RMS, force error, contact, converged, hold"),
    }),
    /*rt_priority_raise=*/hfv::service::kImagePathRaise};

}  // namespace

int hfv::services::ControllerMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::controller_service::ControllerNode node(startup);
    return node.Run();
  });
}
