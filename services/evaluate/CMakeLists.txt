# hfv-evaluate: judges a run against docs/METHOD.md §Bar from ground truth, writes summary.json.
add_executable(hfv-evaluate main.cpp evaluate_node.cpp)
target_link_libraries(hfv-evaluate PRIVATE hfv_enums hfv_metrics hfv_model hfv_service hfv_dds hfv_msgs)
hfv_target_defaults(hfv-evaluate)
