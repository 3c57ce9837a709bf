# hfv-evaluate: judges a run against docs/METHOD.md §Bar from ground truth, writes summary.json.
hfv_add_service(NAME evaluate ENTRY EvaluateMain SOURCES main.cpp evaluate_node.cpp
                DEPS hfv_enums hfv_metrics hfv_model hfv_service hfv_dds hfv_msgs)
