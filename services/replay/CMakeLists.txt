# hfv-replay: publishes hfv-record's MCAP files back onto DDS.
add_library(hfv_replay STATIC replayer.cpp)
target_include_directories(hfv_replay PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_replay PUBLIC hfv_wire hfv_service)
hfv_target_defaults(hfv_replay)

add_executable(hfv-replay main.cpp)
target_link_libraries(hfv-replay PRIVATE hfv_replay)
hfv_target_defaults(hfv-replay)
