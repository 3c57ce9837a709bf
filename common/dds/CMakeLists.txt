# The DDS layer: the only common library that depends on Fast DDS and the generated wire types.
# hfv_dds_decode: the header-only bytes -> message step (decode.hpp), for code without a participant
# (hfv-report, the wire fuzz target).
add_library(hfv_dds_decode INTERFACE)
target_include_directories(hfv_dds_decode INTERFACE ${PROJECT_SOURCE_DIR}/common)
target_link_libraries(hfv_dds_decode INTERFACE hfv_msgs fastcdr)

hfv_add_library(hfv_dds SOURCES participant.cpp endpoint.cpp local_bus.cpp DEPS hfv_dds_decode hfv_msgs fastrtps fastcdr
                Threads::Threads)
target_compile_definitions(hfv_dds PRIVATE HFV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hfv_add_test(local_bus_test SOURCES local_bus_test.cpp DEPS hfv_dds hfv_wire)
