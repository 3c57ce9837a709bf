# hfv-supervisor: a thin main and the Supervisor component over the pure hfv_supervisor library.
add_executable(hfv-supervisor main.cpp supervisor_node.cpp)
target_link_libraries(hfv-supervisor PRIVATE hfv_supervisor hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-supervisor)
