# hfv-record and the topic table the recording tools share (hfv_wire: every topic's type and QoS class,
# type-erased taps and writers of exact CDR payloads, the wire IDL compiled in).
set(HFV_WIRE_IDL ${PROJECT_SOURCE_DIR}/idl/hfv.idl)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${HFV_WIRE_IDL})
file(READ ${HFV_WIRE_IDL} HFV_IDL_TEXT)
configure_file(wire_idl.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/wire_idl.cpp @ONLY)

add_library(hfv_wire STATIC wire.cpp ${CMAKE_CURRENT_BINARY_DIR}/wire_idl.cpp)
target_include_directories(hfv_wire PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_link_libraries(hfv_wire PUBLIC hfv_dds hfv_msgs hfv_mcap)
hfv_target_defaults(hfv_wire)

add_library(hfv_record STATIC recorder.cpp)
target_link_libraries(hfv_record PUBLIC hfv_wire hfv_service hfv_foxglove_json)
hfv_target_defaults(hfv_record)

add_executable(hfv-record main.cpp)
target_link_libraries(hfv-record PRIVATE hfv_record)
hfv_target_defaults(hfv-record)

# The compiled-in IDL decodes what the generated types serialise, field by field.
hfv_add_test(wire_test SOURCES wire_test.cpp DEPS hfv_wire)
