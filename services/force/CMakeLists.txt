# hfv-force: the F/T sensor model and conditioning as a DDS service (common/force does the work).
add_executable(hfv-force main.cpp force_node.cpp)
target_link_libraries(hfv-force PRIVATE hfv_force hfv_model hfv_service hfv_dds)
hfv_target_defaults(hfv-force)
