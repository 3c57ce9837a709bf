// hfv-ik: see ik_node.hpp.
#include "ik_node.hpp"
#include "service/service.hpp"

namespace {

const hfv::service::ServiceInfo kInfo{
    "hfv-ik", "inverse kinematics of the PSM: tool target pose -> joint command, limits and velocity caps",
    "Reads:  PSM1/servo_cp (CartesianPose, command QoS): target X_RT in R, valid=false asks for a hold\n"
    "        PSM1/measured_js (JointState, sensor QoS): the initial guess of each solve\n"
    "        hfv/directive (Directive, command QoS): the jaw opening to command\n"
    "Writes: PSM1/servo_jp (JointCommand, command QoS), PSM1/ik_status (IkStatus, status QoS), hfv/heartbeat.\n"
    "Solver: ik.mode CONVERGE (scaled Newton + damped least squares to tolerance) or SINGLE_STEP (seed parity).\n"
    "Safe output: invalid/unreachable/not converged/stale -> the joints latched when the hold began.\n",
    /*realtime_loop=*/true};

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::ik_service::IkNode node(startup);
    return node.Run();
  });
}
