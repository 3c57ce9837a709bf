# hfv-ik: tool target pose -> joint command.
hfv_add_service(NAME ik ENTRY IkMain SOURCES main.cpp ik_node.cpp DEPS hfv_ik hfv_model hfv_service hfv_dds hfv_msgs)
