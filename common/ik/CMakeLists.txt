hfv_add_library(hfv_ik SOURCES ik.cpp ik_hold.cpp DEPS hfv_kinematics hfv_frames hfv_enums Eigen3::Eigen)
hfv_add_test(ik_test SOURCES ik_test.cpp DEPS hfv_ik hfv_alloc_count)
hfv_add_test(ik_hold_test SOURCES ik_hold_test.cpp DEPS hfv_ik)
