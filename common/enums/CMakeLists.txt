# The wire types' enumerated values and their names (idl/hfv.idl's constant groups), header-only, without Fast DDS
# or generated types. The test compares every value with the generated header.
add_library(hfv_enums INTERFACE)
target_include_directories(hfv_enums INTERFACE ${PROJECT_SOURCE_DIR}/common)

hfv_add_test(wire_enums_test SOURCES wire_enums_test.cpp DEPS hfv_enums hfv_msgs)
