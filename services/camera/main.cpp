// hfv-camera: see camera_node.hpp.
#include "camera_node.hpp"
#include "service/service.hpp"

namespace {

const hfv::service::ServiceInfo kInfo{
    "hfv-camera", "feature extraction from the endoscope image: landmark blobs, ordering, depth, desired features",
    "Reads:  ECM/image_raw (CameraImage RGB8, sensor QoS, taken into one buffer: malformed images counted)\n"
    "        hfv/ground_truth (GroundTruth, status QoS): only for features.depth_source DEPTH_TRUTH or ORACLE\n"
    "Writes: hfv/features (Features, sensor QoS): s (4 points, px from the principal point), depths, validity\n"
    "        hfv/spot_targets (SpotTargets, state QoS): the target-coloured quartet (spot_id TARGET_QUARTET; the\n"
    "        oracle: every spot by its index): s_d, depths, the spot frame estimate (normal, position, x axis)\n"
    "        and its uncertainty, latched/visible\n"
    "        hfv/heartbeat\n"
    "Modes:  features.source IMAGE (blobs in the image) or ORACLE (projected ground truth, seed parity);\n"
    "        features.depth_source DEPTH_PNP (default), DEPTH_TRUTH (seed parity) or DEPTH_DESIRED.\n"
    "Each output carries the tick of the image it comes from.\n",
    /*realtime_loop=*/true};

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {}, [](const hfv::service::Startup& startup) {
    hfv::camera_service::CameraNode node(startup);
    return node.Run();
  });
}
