// ExtractorParams of hfv-camera from the validated system config and its Scene (common/model): intrinsics,
// landmark geometry and colours, told marker height, spot frames seen from the camera, depth mode and source.
// Not real-time safe; throws hfv::config::ConfigError naming the config field when a value is rejected.
#pragma once

#include "config/system_config.hpp"
#include "model/model.hpp"
#include "vision/extractor.hpp"

namespace hfv::vision {

/// features.source ORACLE -> oracle; features.depth_source PNP / TRUTH / DESIRED -> DepthMode; camera.blur_sigma_px
/// sizes the blob windows; X_CS_i = X_WC^-1 X_WS_i.
ExtractorParams MakeExtractorParams(const config::System& system, const model::Scene& scene);

}  // namespace hfv::vision
