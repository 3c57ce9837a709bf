#include "foxglove/foxglove_json.hpp"

#include <cstring>

namespace hfv::foxglove {

namespace {

// Pieces shared by the schema texts.
const char* kTimeDef = R"({"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}})";
const char* kVec3Def = R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}})";
const char* kQuatDef = R"({"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}})";
const char* kColorDef = R"({"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}})";

std::string Replace(std::string text, const std::string& key, const std::string& value) {
  for (size_t at = text.find(key); at != std::string::npos; at = text.find(key, at + value.size())) {
    text.replace(at, key.size(), value);
  }
  return text;
}

std::string Fill(std::string text) {
  text = Replace(text, "$TIME", kTimeDef);
  text = Replace(text, "$VEC3", kVec3Def);
  text = Replace(text, "$QUAT", kQuatDef);
  text = Replace(text, "$COLOR", kColorDef);
  text = Replace(text, "$POSE", R"({"type":"object","properties":{"position":$VEC3,"orientation":$QUAT}})");
  return Replace(Replace(text, "$VEC3", kVec3Def), "$QUAT", kQuatDef);
}

}  // namespace

const std::string& RawImageSchema() {
  static const std::string text = Fill(R"json({
  "title": "foxglove.RawImage",
  "description": "A raw image (hfv: the endoscope camera frame)",
  "type": "object",
  "properties": {
    "timestamp": $TIME,
    "frame_id": {"type": "string"},
    "width": {"type": "integer", "minimum": 0},
    "height": {"type": "integer", "minimum": 0},
    "encoding": {"type": "string"},
    "step": {"type": "integer", "minimum": 0},
    "data": {"type": "string", "contentEncoding": "base64"}
  }
})json");
  return text;
}

const std::string& SceneUpdateSchema() {
  static const std::string text = Fill(R"json({
  "title": "foxglove.SceneUpdate",
  "description": "An update to the entities of a 3D scene (hfv: arm, skin, landmarks, spot frames, force)",
  "type": "object",
  "properties": {
    "deletions": {"type": "array", "items": {"type": "object", "properties": {
      "timestamp": $TIME, "type": {"type": "integer"}, "id": {"type": "string"}}}},
    "entities": {"type": "array", "items": {"type": "object", "properties": {
      "timestamp": $TIME,
      "frame_id": {"type": "string"},
      "id": {"type": "string"},
      "lifetime": $TIME,
      "frame_locked": {"type": "boolean"},
      "metadata": {"type": "array", "items": {"type": "object", "properties": {
        "key": {"type": "string"}, "value": {"type": "string"}}}},
      "arrows": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "shaft_length": {"type": "number"}, "shaft_diameter": {"type": "number"},
        "head_length": {"type": "number"}, "head_diameter": {"type": "number"}, "color": $COLOR}}},
      "cubes": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "size": $VEC3, "color": $COLOR}}},
      "spheres": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "size": $VEC3, "color": $COLOR}}},
      "cylinders": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "size": $VEC3, "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"},
        "color": $COLOR}}},
      "lines": {"type": "array", "items": {"type": "object", "properties": {
        "type": {"type": "integer"}, "pose": $POSE, "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": $VEC3}, "color": $COLOR,
        "colors": {"type": "array", "items": $COLOR}, "indices": {"type": "array", "items": {"type": "integer"}}}}},
      "triangles": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "points": {"type": "array", "items": $VEC3}, "color": $COLOR,
        "colors": {"type": "array", "items": $COLOR}, "indices": {"type": "array", "items": {"type": "integer"}}}}},
      "texts": {"type": "array", "items": {"type": "object", "properties": {
        "pose": $POSE, "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
        "scale_invariant": {"type": "boolean"}, "color": $COLOR, "text": {"type": "string"}}}},
      "models": {"type": "array", "items": {"type": "object"}}
    }}}
  }
})json");
  return text;
}

const std::string& FrameTransformsSchema() {
  static const std::string text = Fill(R"json({
  "title": "foxglove.FrameTransforms",
  "description": "Transforms between frames (hfv: W, R, C, T and the spot frames)",
  "type": "object",
  "properties": {
    "transforms": {"type": "array", "items": {"type": "object", "properties": {
      "timestamp": $TIME,
      "parent_frame_id": {"type": "string"},
      "child_frame_id": {"type": "string"},
      "translation": $VEC3,
      "rotation": $QUAT
    }}}
  }
})json");
  return text;
}

std::string Base64(const uint8_t* data, size_t size) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.resize(4 * ((size + 2) / 3));
  size_t o = 0, i = 0;
  for (; i + 3 <= size; i += 3) {
    const uint32_t v = (uint32_t{data[i]} << 16) | (uint32_t{data[i + 1]} << 8) | data[i + 2];
    out[o++] = kAlphabet[(v >> 18) & 63];
    out[o++] = kAlphabet[(v >> 12) & 63];
    out[o++] = kAlphabet[(v >> 6) & 63];
    out[o++] = kAlphabet[v & 63];
  }
  if (i < size) {
    const bool two = i + 1 < size;
    const uint32_t v = (uint32_t{data[i]} << 16) | (two ? uint32_t{data[i + 1]} << 8 : 0);
    out[o++] = kAlphabet[(v >> 18) & 63];
    out[o++] = kAlphabet[(v >> 12) & 63];
    out[o++] = two ? kAlphabet[(v >> 6) & 63] : '=';
    out[o++] = '=';
  }
  return out;
}

nlohmann::json Time(int64_t stamp_ns) {
  const uint64_t ns = stamp_ns > 0 ? static_cast<uint64_t>(stamp_ns) : 0;
  return {{"sec", ns / 1000000000ull}, {"nsec", ns % 1000000000ull}};
}

const char* EncodingName(uint32_t encoding) {
  switch (encoding) {
    case hfv::msg::ENCODING_RGB8: return "rgb8";
    case hfv::msg::ENCODING_BGR8: return "bgr8";
    case hfv::msg::ENCODING_MONO8: return "mono8";
    default: return "";
  }
}

std::string RawImageJson(const hfv::msg::CameraImage& image) {
  const std::string encoding = EncodingName(image.encoding());
  const uint32_t channels = encoding == "mono8" ? 1 : 3;
  const uint64_t bytes = uint64_t{image.step()} * image.height();
  if (encoding.empty() || image.width() == 0 || image.step() < uint64_t{image.width()} * channels ||
      bytes > image.data().size()) {
    return "";
  }
  const auto& id = image.header().frame_id();
  const size_t id_len = strnlen(id.data(), id.size());
  nlohmann::json j;
  j["timestamp"] = Time(image.header().stamp_ns());
  j["frame_id"] = id_len > 0 ? std::string(id.data(), id_len) : std::string("C");
  j["width"] = image.width();
  j["height"] = image.height();
  j["encoding"] = encoding;
  j["step"] = image.step();
  j["data"] = Base64(image.data().data(), static_cast<size_t>(bytes));
  return j.dump();
}

}  // namespace hfv::foxglove
