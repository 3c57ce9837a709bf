// hfv-ecm: see ecm_node.hpp.
#include "entry.hpp"
#include "ecm_node.hpp"
#include "service/service.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::Writes;

const hfv::service::ServiceInfo kInfo{
    "hfv-ecm", "moves the endoscope (ECM) to keep the tool and the target in view and at a working distance",
    "Law: common/ecm EcmViewLaw with the config's ecm_view block (region, working distance, deadbands, gains,\n"
    "caps); needs ecm_view { enabled: true }, else it exits 1 saying so.\n"
    "Safe output: ECM joints missing, stale or not finite -> the joints latched when the hold began; a restart\n"
    "holds 0.5 s first. Out of contact it tracks; in contact it moves only to keep points from leaving the image.\n",
    /*realtime_loop=*/false,
    hfv::service::DeclarePorts({
        Reads(topics::kEcmMeasuredJs, "the ECM joints; drives the tick"),
        Reads(topics::kFeatures, "the tool's 4 landmark pixels (from the principal point) when valid"),
        Reads(topics::kSpotTargets, "the TARGET_QUARTET entry: its spot position in C, image point and depth"),
        Reads(topics::kMeasuredCf, "in_contact (unhealthy or missing: taken as in contact)"),
        Reads(topics::kMeasuredCp, "the tool pose in R: its landmarks projected where the image lost them"),
        Writes(topics::kEcmServoJp, "ECM joint targets [rad, rad, m, rad] at the end of the tick, header tick n"),
    })};

}  // namespace

int hfv::services::EcmMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::ecm_service::EcmNode node(startup);
    return node.Run();
  });
}
