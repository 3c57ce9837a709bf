hfv_add_library(hfv_kinematics SOURCES dh_chain.cpp dvrk_models.cpp DEPS hfv_frames Eigen3::Eigen)
hfv_add_test(kinematics_test SOURCES kinematics_test.cpp DEPS hfv_kinematics)
