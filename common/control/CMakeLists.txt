hfv_add_library(hfv_control SOURCES step_limits.cpp home_law.cpp hybrid_law.cpp DEPS hfv_camera hfv_frames Eigen3::Eigen)
hfv_add_test(control_test SOURCES control_test.cpp DEPS hfv_control)
