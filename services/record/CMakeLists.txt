# hfv-record: every topic of common/wire's table into an MCAP file (common/mcap).
add_library(hfv_record STATIC recorder.cpp)
target_include_directories(hfv_record PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_record PUBLIC hfv_wire hfv_service hfv_foxglove_json)
hfv_target_defaults(hfv_record)

hfv_add_service(NAME record ENTRY RecordMain SOURCES main.cpp DEPS hfv_record)
