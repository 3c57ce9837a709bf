hfv_add_library(hfv_control SOURCES step_limits.cpp home_law.cpp hybrid_law.cpp spot_frame.cpp plate_roll.cpp marker_height.cpp
                 DEPS hfv_camera hfv_frames hfv_ik hfv_kinematics Eigen3::Eigen)
hfv_add_test(control_test SOURCES control_test.cpp DEPS hfv_control)
hfv_add_test(spot_frame_test SOURCES spot_frame_test.cpp DEPS hfv_control)
hfv_add_test(plate_roll_test SOURCES plate_roll_test.cpp DEPS hfv_control)
hfv_add_test(marker_height_test SOURCES marker_height_test.cpp DEPS hfv_control)

# Per-tick costs of FK + Jacobian, IK, interaction matrix + pseudo-inverse and the hybrid law (label bench).
find_package(benchmark REQUIRED)
add_executable(control_bench control_bench.cpp)
target_link_libraries(control_bench PRIVATE hfv_control hfv_ik hfv_kinematics benchmark::benchmark)
hfv_target_defaults(control_bench)
add_test(NAME control_bench COMMAND control_bench --benchmark_min_time=0.2)
set_tests_properties(control_bench PROPERTIES LABELS bench)
