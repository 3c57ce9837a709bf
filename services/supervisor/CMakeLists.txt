# hfv-supervisor: a thin main and the Supervisor component over the pure hfv_supervisor library.
hfv_add_service(NAME supervisor ENTRY SupervisorMain SOURCES main.cpp supervisor_node.cpp
                DEPS hfv_supervisor hfv_model hfv_service hfv_dds hfv_msgs)
