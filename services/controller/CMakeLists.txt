# hfv-controller: hybrid force-vision law, home law, retract and hold.
add_executable(hfv-controller main.cpp controller_node.cpp)
target_link_libraries(hfv-controller PRIVATE hfv_control hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-controller)
