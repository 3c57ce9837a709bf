// hfv-foxglove: a live bridge from the hfv topics to Foxglove over its WebSocket protocol
// (subprotocol foxglove.websocket.v1), in one process that writes nothing on DDS but its heartbeat.
//
// Listens on --address (default 127.0.0.1: nothing leaves the host unless asked) and --port (default 8765).
// On a client's connection it sends serverInfo (capabilities "time" and "parameters") and one advertise with
// every channel:
//   - every hfv topic (common/dds/topics.hpp) as encoding "cdr", schemaEncoding "omgidl", schemaName the wire
//     type (e.g. hfv::msg::JointState), schema the IDL that type needs, cut from idl/hfv.idl exactly as
//     hfv-record stores it; the payload is the sample's CDR bytes with their encapsulation header;
//   - foxglove/image (foxglove.RawImage), foxglove/scene (foxglove.SceneUpdate) and foxglove/tf
//     (foxglove.FrameTransforms) as encoding "json", schemaEncoding "jsonschema" (foxglove_json.hpp, scene.hpp).
// subscribe / unsubscribe start and stop a channel for that client; each sample then goes out as a binary
// Message Data frame (opcode 1, subscription id, timestamp = header.stamp_ns, payload). Time frames (opcode 2)
// carry the stamp of each hfv/clock sample: in lockstep that is sim time, so Foxglove's clock follows the sim;
// every message's timestamp comes from the same clock (header.stamp_ns).
// Rates: every sample of an hfv topic is forwarded, except the camera: ECM/image_raw and foxglove/image at most
// `image_rate_hz` frames per wall-clock second (parameter, default --image-rate 5), foxglove/scene and
// foxglove/tf at most `scene_rate_hz` (default --scene-rate 10). A client sets them with setParameters
// (0 stops the stream, at most 30) and reads them with getParameters; the values are the server's, for every
// client. A client that does not keep up (more than 32 MiB waiting in its socket) loses messages rather than
// slowing anything: they are counted and printed at exit. The sim never waits for the bridge. A sample is
// copied and queued only for a topic some client needs (the clock while any client is connected; joint state,
// landmark colours, force and the ECM's camera pose while the scene or the transforms are watched).
// Stops on SIGINT/SIGTERM: closes every connection (going away) and prints what it sent.
#pragma once

#include <string>

#include "service/service.hpp"

namespace hfv::foxglove {

struct BridgeOptions {
  std::string address = "127.0.0.1";
  int port = 8765;
  double image_rate_hz = 5.0;
  double scene_rate_hz = 10.0;
};

/// Parses the bridge's flags (service::CommonOptions::extra). Throws std::invalid_argument.
BridgeOptions ParseBridgeOptions(const std::vector<std::string>& extra);

/// Runs until stopped; returns the exit code (0 on a clean stop, 1 if the port cannot be opened).
int RunBridge(const service::Startup& startup, const BridgeOptions& options);

}  // namespace hfv::foxglove
