# hfv-ecm: image features and ECM joints -> ECM joint command (the endoscope follows the work).
add_executable(hfv-ecm main.cpp ecm_node.cpp)
target_link_libraries(hfv-ecm PRIVATE hfv_ecm hfv_control hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-ecm)
