# hfv-monitor: list / echo / hz / delay / status beside a live system.
add_executable(hfv-monitor main.cpp monitor.cpp)
target_include_directories(hfv-monitor PRIVATE ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv-monitor PRIVATE hfv_enums hfv_wire hfv_service)
hfv_target_defaults(hfv-monitor)
