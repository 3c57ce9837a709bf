# hfv-ecm: image features and ECM joints -> ECM joint command (the endoscope follows the work).
hfv_add_service(NAME ecm ENTRY EcmMain SOURCES main.cpp ecm_node.cpp
                DEPS hfv_ecm hfv_control hfv_model hfv_service hfv_dds hfv_msgs)
