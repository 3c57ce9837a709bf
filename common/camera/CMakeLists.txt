hfv_add_library(hfv_camera SOURCES pinhole.cpp DEPS hfv_frames Eigen3::Eigen)
hfv_add_test(camera_test SOURCES camera_test.cpp DEPS hfv_camera)
