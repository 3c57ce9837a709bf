# hfv-sim's physics core: the Bullet (float64) world with the PSM multibody, servos, jaw and skin; the command
# guard is common/guard.
find_package(PkgConfig REQUIRED)
pkg_check_modules(BULLET64 REQUIRED IMPORTED_TARGET bullet-float64)
find_package(benchmark REQUIRED)

add_library(hfv_sim_world STATIC skin.cpp world.cpp ecm_servo.cpp)
target_include_directories(hfv_sim_world PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_sim_world PUBLIC hfv_guard hfv_kinematics hfv_frames hfv_surface Eigen3::Eigen PRIVATE PkgConfig::BULLET64)
hfv_target_defaults(hfv_sim_world)

# The endoscope view (scene composition and landmark truth), the frame pipeline (rendering, the render thread) and
# the process (DDS, clocks) around the world.
add_library(hfv_sim_node STATIC scene_view.cpp frame_pipeline.cpp sim_node.cpp)
target_include_directories(hfv_sim_node PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_sim_node PUBLIC hfv_sim_world hfv_render hfv_model hfv_camera hfv_service hfv_dds hfv_msgs hfv_latency_histogram)
hfv_target_defaults(hfv_sim_node)

hfv_add_service(NAME sim ENTRY SimMain SOURCES main.cpp DEPS hfv_sim_node)

hfv_add_test(sim_world_test SOURCES world_test.cpp DEPS hfv_sim_world hfv_kinematics TIMEOUT 120)
hfv_add_test(sim_ecm_servo_test SOURCES ecm_servo_test.cpp DEPS hfv_sim_world hfv_kinematics)

add_executable(sim_world_bench sim_world_bench.cpp)
target_link_libraries(sim_world_bench PRIVATE hfv_sim_world hfv_kinematics benchmark::benchmark)
hfv_target_defaults(sim_world_bench)
add_test(NAME sim_world_bench COMMAND sim_world_bench --benchmark_min_time=0.2)
set_tests_properties(sim_world_bench PROPERTIES LABELS bench)
