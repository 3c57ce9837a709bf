hfv_add_library(hfv_control SOURCES step_limits.cpp home_law.cpp hybrid_law.cpp spot_frame.cpp plate_roll.cpp marker_height.cpp
                 controller_hold.cpp DEPS hfv_camera hfv_frames hfv_ik hfv_kinematics hfv_enums Eigen3::Eigen)
hfv_add_test(control_test SOURCES control_test.cpp DEPS hfv_control)
hfv_add_test(spot_frame_test SOURCES spot_frame_test.cpp DEPS hfv_control)
hfv_add_test(plate_roll_test SOURCES plate_roll_test.cpp DEPS hfv_control)
hfv_add_test(marker_height_test SOURCES marker_height_test.cpp DEPS hfv_control)
hfv_add_test(controller_hold_test SOURCES controller_hold_test.cpp DEPS hfv_control)

# Per-tick costs of FK + Jacobian, IK, interaction matrix + pseudo-inverse and the hybrid law (label bench).
hfv_add_bench(control_bench SOURCES control_bench.cpp DEPS hfv_control hfv_ik hfv_kinematics)
