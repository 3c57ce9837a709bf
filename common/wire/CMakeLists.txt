# The topic table the topic-generic tools share (hfv-record, hfv-replay, hfv-monitor, hfv-foxglove): every
# topic's type and QoS class, type-erased taps and writers of exact CDR payloads, the wire IDL compiled in.
set(HFV_WIRE_IDL ${PROJECT_SOURCE_DIR}/idl/hfv.idl)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${HFV_WIRE_IDL})
file(READ ${HFV_WIRE_IDL} HFV_IDL_TEXT)
configure_file(wire_idl.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/wire_idl.cpp @ONLY)

hfv_add_library(hfv_wire SOURCES wire.cpp ${CMAKE_CURRENT_BINARY_DIR}/wire_idl.cpp DEPS hfv_dds hfv_msgs hfv_mcap)

# The compiled-in IDL decodes what the generated types serialise, field by field.
hfv_add_test(wire_test SOURCES wire_test.cpp DEPS hfv_wire)
