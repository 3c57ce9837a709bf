# The DDS layer: the only common library that depends on Fast DDS and the generated wire types.
hfv_add_library(hfv_dds SOURCES participant.cpp endpoint.cpp DEPS hfv_msgs fastrtps fastcdr Threads::Threads)
target_compile_definitions(hfv_dds PRIVATE HFV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
