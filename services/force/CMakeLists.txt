# hfv-force: the F/T sensor model and conditioning as a DDS service (common/force does the work).
hfv_add_service(NAME force ENTRY ForceMain SOURCES main.cpp force_node.cpp DEPS hfv_force hfv_model hfv_service hfv_dds)
