# hfv-config: validates configs and merges scenario overlays (deploy/demo --scenario).
add_executable(hfv-config main.cpp config_tool_node.cpp)
target_link_libraries(hfv-config PRIVATE hfv_config hfv_model)
hfv_target_defaults(hfv-config)
