hfv_add_library(hfv_ik SOURCES ik.cpp DEPS hfv_kinematics hfv_frames Eigen3::Eigen)
hfv_add_test(ik_test SOURCES ik_test.cpp DEPS hfv_ik)
