# The JSON encodings of Foxglove's own schemas (hfv_foxglove_json): hfv-record's foxglove.RawImage channel.

add_library(hfv_foxglove_json STATIC foxglove_json.cpp)
target_include_directories(hfv_foxglove_json PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_foxglove_json PUBLIC hfv_msgs nlohmann_json::nlohmann_json)
hfv_target_defaults(hfv_foxglove_json)

