# hfv-controller: hybrid force-vision law, home law, retract and hold.
hfv_add_service(NAME controller ENTRY ControllerMain SOURCES main.cpp controller_node.cpp
                DEPS hfv_control hfv_model hfv_service hfv_dds hfv_msgs)
