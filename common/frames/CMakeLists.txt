hfv_add_library(hfv_frames SOURCES frames.cpp DEPS Eigen3::Eigen)
hfv_add_test(frames_test SOURCES frames_test.cpp DEPS hfv_frames)
