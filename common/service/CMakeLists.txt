# The frame every hfv-<name> process shares: command line, config, signals, heartbeat.
hfv_add_library(hfv_service SOURCES service.cpp heartbeat_monitor.cpp log.cpp component.cpp ports.cpp start_gate.cpp
                DEPS hfv_config hfv_dds hfv_enums)
target_compile_definitions(hfv_service PRIVATE HFV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hfv_add_test(service_test SOURCES service_test.cpp DEPS hfv_service)
hfv_add_test(heartbeat_monitor_test SOURCES heartbeat_monitor_test.cpp DEPS hfv_service)
hfv_add_test(log_test SOURCES log_test.cpp DEPS hfv_service)
hfv_add_test(component_test SOURCES component_test.cpp DEPS hfv_service)
hfv_add_test(start_gate_test SOURCES start_gate_test.cpp DEPS hfv_service)
