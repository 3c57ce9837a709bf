// Foxglove's own message schemas as hfv writes them, in their JSON encoding ("json" messages, "jsonschema"
// schemas), for hfv-foxglove's live channels and hfv-record's image channel:
//   foxglove.RawImage        the camera frame (ECM/image_raw) as Foxglove's Image panel reads it;
//   foxglove.SceneUpdate     entities of the 3D panel (built by scene.hpp);
//   foxglove.FrameTransforms the frames W, R, C, T and the spot frames.
// The field names and meanings follow Foxglove's published schema documentation; the JSON Schema texts here
// are hfv's own, restricted to the fields hfv fills. Bytes (an image's data) are base64 in JSON, as Foxglove
// expects. Times are {sec, nsec} of the hfv stamp (sim time in lockstep, CLOCK_MONOTONIC in realtime).
// Not real-time safe: everything allocates.
#pragma once

#include <hfv/msg/hfv.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

namespace hfv::foxglove {

/// The derived channels' topics (the same on the WebSocket and in an MCAP file).
inline constexpr const char* kImageTopic = "foxglove/image";
inline constexpr const char* kSceneTopic = "foxglove/scene";
inline constexpr const char* kTransformsTopic = "foxglove/tf";

inline constexpr const char* kRawImageSchemaName = "foxglove.RawImage";
inline constexpr const char* kSceneUpdateSchemaName = "foxglove.SceneUpdate";
inline constexpr const char* kFrameTransformsSchemaName = "foxglove.FrameTransforms";

/// JSON Schema texts (draft 2020-12) of the three types.
const std::string& RawImageSchema();
const std::string& SceneUpdateSchema();
const std::string& FrameTransformsSchema();

/// RFC 4648 base64 with padding.
std::string Base64(const uint8_t* data, size_t size);

/// {"sec": s, "nsec": ns} of a stamp in nanoseconds (negative stamps become 0).
nlohmann::json Time(int64_t stamp_ns);

/// "rgb8", "bgr8" or "mono8" for an hfv ImageEncoding; "" for anything else.
const char* EncodingName(uint32_t encoding);

/// The frame as foxglove.RawImage JSON text: timestamp = header.stamp_ns, frame_id "C" (the header's, if set),
/// width, height, encoding, step, and the first height * step bytes as base64. Returns "" when the image is
/// inconsistent (unknown encoding, step or size beyond the buffer).
std::string RawImageJson(const hfv::msg::CameraImage& image);

}  // namespace hfv::foxglove
