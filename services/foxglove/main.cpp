// hfv-foxglove: the live bridge to Foxglove (see bridge.hpp).
#include "foxglove/bridge.hpp"
#include "service/service.hpp"

namespace {

const hfv::service::ServiceInfo kInfo{
    "hfv-foxglove",
    "live bridge from the hfv topics to Foxglove (WebSocket, subprotocol foxglove.websocket.v1)",
    "Reads:  every hfv topic, QoS class of each in the run's clock mode; a sample is copied only for a topic\n"
    "        some client needs (the camera at the image rate).\n"
    "Writes: hfv/heartbeat (service \"foxglove\"; lockstep: STARTING until the loop's streams have writers\n"
    "        here, then ACTIVE, so that `hfv-sim --await ...,foxglove` loses no tick to the clients).\n"
    "        Serves ws://ADDRESS:PORT (default 127.0.0.1:8765): every hfv topic as cdr with\n"
    "        its omgidl schema, foxglove/image (foxglove.RawImage), foxglove/scene (foxglove.SceneUpdate: arm\n"
    "        from FK of the measured joints, skin, landmarks in their colours, spot frames, force arrow) and\n"
    "        foxglove/tf (foxglove.FrameTransforms), all json; time frames from hfv/clock (sim time in\n"
    "        lockstep). Parameters image_rate_hz and scene_rate_hz can be set by a client.\n"
    "Layout: configs/foxglove/hfv_layout.json (Foxglove: import it, then open a connection to the address).\n"
    "Stops on SIGINT/SIGTERM; prints messages sent and dropped per channel.\n"
    "Extra flags:\n"
    "  --address IP             address to listen on (default 127.0.0.1: loopback only)\n"
    "  --port N                 TCP port (default 8765)\n"
    "  --image-rate HZ          camera frames per wall-clock second, 0-30 (default 5)\n"
    "  --scene-rate HZ          scene and transform updates per wall-clock second, 0-30 (default 10)\n"};

}  // namespace

int main(int argc, char** argv) {
  return hfv::service::Main(argc, argv, kInfo, {"--address", "--port", "--image-rate", "--scene-rate"},
                            [](const hfv::service::Startup& startup) {
                              return hfv::foxglove::RunBridge(startup,
                                                              hfv::foxglove::ParseBridgeOptions(startup.options.extra));
                            });
}
