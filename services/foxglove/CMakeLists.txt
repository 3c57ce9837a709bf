# hfv-foxglove: the live bridge to Foxglove (foxglove.websocket.v1), on common/foxglove's JSON encodings.

# The scene of Foxglove's 3D panel (config + FK).
add_library(hfv_foxglove_scene STATIC scene.cpp)
target_include_directories(hfv_foxglove_scene PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_foxglove_scene PUBLIC hfv_foxglove_json hfv_model hfv_kinematics)
hfv_target_defaults(hfv_foxglove_scene)

# The bridge: websocketpp on standalone asio (Debian's libwebsocketpp-dev, libasio-dev; no Boost).
find_package(websocketpp REQUIRED)
add_executable(hfv-foxglove main.cpp bridge.cpp)
target_compile_definitions(hfv-foxglove PRIVATE ASIO_STANDALONE _WEBSOCKETPP_CPP11_STL_)
target_link_libraries(hfv-foxglove PRIVATE hfv_foxglove_scene hfv_wire hfv_service Threads::Threads)
hfv_target_defaults(hfv-foxglove)

# The scene, the encodings and the layout file (configs/foxglove/hfv_layout.json) against the served topics.
hfv_add_test(foxglove_scene_test SOURCES foxglove_scene_test.cpp DEPS hfv_foxglove_scene hfv_config hfv_wire)
