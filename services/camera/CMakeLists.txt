# hfv-camera: features and desired features from the endoscope image.
hfv_add_service(NAME camera ENTRY CameraMain SOURCES main.cpp camera_node.cpp
                DEPS hfv_vision hfv_model hfv_service hfv_dds hfv_msgs)

hfv_add_test(camera_scene_test SOURCES camera_scene_test.cpp DEPS hfv_vision hfv_sim_node hfv_ik hfv_model opencv_imgcodecs opencv_imgproc TIMEOUT 120)
set_tests_properties(camera_scene_test PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
