hfv_add_library(hfv_ecm SOURCES view_law.cpp DEPS hfv_kinematics hfv_camera hfv_frames Eigen3::Eigen)
hfv_add_test(ecm_test SOURCES view_law_test.cpp DEPS hfv_ecm hfv_alloc_count)
