# hfv-camera: features and desired features from the endoscope image.
add_executable(hfv-camera main.cpp camera_node.cpp)
target_link_libraries(hfv-camera PRIVATE hfv_vision hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-camera)

hfv_add_test(camera_scene_test SOURCES camera_scene_test.cpp DEPS hfv_vision hfv_sim_node hfv_ik hfv_model opencv_imgcodecs opencv_imgproc TIMEOUT 120)
set_tests_properties(camera_scene_test PROPERTIES WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
