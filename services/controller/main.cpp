// hfv-controller: see controller_node.hpp.
#include "controller_node.hpp"
#include "service/service.hpp"

namespace {

const hfv::service::ServiceInfo kInfo{
    "hfv-controller",
    "hybrid force-vision law (servo), home law, retract and hold: tool target pose in the RCM frame",
    "Reads:  hfv/features (Features), hfv/spot_targets (SpotTargets), PSM1/body/measured_cf (FilteredWrench),\n"
    "        PSM1/measured_js (JointState), hfv/directive (Directive: mode HOME/SERVO/RETRACT/HOLD, spot)\n"
    "Writes: PSM1/servo_cp (CartesianPose X_RT target, command QoS; valid=false while holding),\n"
    "        hfv/control_status (ControlStatus: servo/image error px RMS, force error, contact, saturation,\n"
    "        converged, hold reason), hfv/heartbeat.\n"
    "Law: docs/METHOD.md §Law (s* = s_d - L Ad(X_CS) d_S, xi_T = Ad(X_TC)(-L^+ e), step = K_T xi_T, limited), gains,\n"
    "compliance, force mode and depth choice from the config's controller section.\n"
    "Safe output: invalid features or spot target, unhealthy force, stale or non-finite input -> hold.\n",
    /*realtime_loop=*/true};

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::controller_service::ControllerNode node(startup);
    return node.Run();
  });
}
