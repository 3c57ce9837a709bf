# hfv-ik: tool target pose -> joint command.
add_executable(hfv-ik main.cpp ik_node.cpp)
target_link_libraries(hfv-ik PRIVATE hfv_ik hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-ik)
