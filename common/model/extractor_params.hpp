// vision::ExtractorParams of hfv-camera (common/vision) from the validated system config and its Scene: intrinsics,
// landmark geometry and colours, told marker height, spot frames seen from the camera, depth mode and source.
// Not real-time safe; throws hfv::config::ConfigError naming the config field when a value is rejected.
#pragma once

#include "config/system_config.hpp"
#include "model/model.hpp"
#include "vision/extractor.hpp"

namespace hfv::model {

/// features.source ORACLE -> oracle; features.depth_source PNP / TRUTH / DESIRED -> DepthMode; camera.blur_sigma_px
/// sizes the blob windows; X_CS_i = X_WC^-1 X_WS_i.
vision::ExtractorParams MakeExtractorParams(const config::System& system, const Scene& scene);

}  // namespace hfv::model
