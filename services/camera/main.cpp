// hfv-camera: see camera_node.hpp.
#include "entry.hpp"
#include "camera_node.hpp"
#include "service/service.hpp"

namespace {

namespace topics = hfv::dds::topics;
using hfv::service::Reads;
using hfv::service::ReadsOptional;
using hfv::service::Writes;

const hfv::service::ServiceInfo kInfo{
    "hfv-camera", "feature extraction from the endoscope image: landmark blobs, ordering, depth, desired features",
    "Modes:  features.source IMAGE (blobs in the image) or ORACLE (projected ground truth, seed parity);\n"
    "        features.depth_source DEPTH_PNP (default), DEPTH_TRUTH (seed parity) or DEPTH_DESIRED.\n"
    "hfv/spot_targets holds the target-coloured quartet (spot_id TARGET_QUARTET; the oracle: every spot by its\n"
    "index): s_d, depths, the spot frame estimate (normal, position, x axis) and its uncertainty, latched/visible.\n"
    "Each output carries the tick of the image it comes from.\n",
    /*realtime_loop=*/true,
    hfv::service::DeclarePorts({
        Reads(topics::kImage, "RGB8, taken into one buffer; malformed images counted"),
        ReadsOptional(topics::kGroundTruth, "only for features.depth_source DEPTH_TRUTH or ORACLE"),
        ReadsOptional(topics::kEcmMeasuredCp, "a moving endoscope only (ecm_view): each image's camera pose"),
        Writes(topics::kFeatures, "s (4 points, px from the principal point), depths, validity"),
        Writes(topics::kSpotTargets, "the target quartet's s_d, depths and spot frame estimate"),
    }),
    /*rt_priority_raise=*/hfv::service::kImagePathRaise};

}  // namespace

int hfv::services::CameraMain(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::camera_service::CameraNode node(startup);
    return node.Run();
  });
}
