# Feature extraction of hfv-camera: landmark blobs, quartet ordering and PnP, features and desired features.
# OpenCV (core, imgproc, calib3d) and the camera/frames libraries; no DDS, no config schema (its parameters from the
# config: common/model/extractor_params.hpp).
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)
hfv_add_library(hfv_vision SOURCES blobs.cpp quartet.cpp extractor.cpp
                DEPS hfv_camera hfv_frames ${OpenCV_LIBS})
target_include_directories(hfv_vision SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
# The screening loop (every 4th pixel of every 4th row) relies on auto-vectorisation (see render/CMakeLists.txt and
# BlobDetector::Detect; check with -fopt-info-vec).
target_compile_options(hfv_vision PRIVATE -O3 -fno-math-errno -fno-trapping-math)

# Test support: the default scene put together for hfv_render (tests, bench, the hfv-camera process test).
hfv_add_library(hfv_vision_testing SOURCES testing/scene_render.cpp DEPS hfv_vision hfv_render hfv_model)

hfv_add_test(vision_test SOURCES vision_test.cpp DEPS hfv_vision hfv_vision_testing TIMEOUT 600)

hfv_add_bench(vision_bench SOURCES vision_bench.cpp DEPS hfv_vision hfv_vision_testing)
