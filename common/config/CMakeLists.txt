# Config library: protobuf schemas (proto/hfv/config/*.proto, compiled by protoc into the build tree at build
# time) and the text-format loader with validation. Depends on protobuf and Eigen, never on Fast DDS.
set(HFV_CONFIG_PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto)
# Paths under proto/hfv/ without ".proto": configs, and the run summary that deploy/demo writes.
set(HFV_CONFIG_PROTOS config/options config/geometry config/system report/summary)
set(HFV_CONFIG_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)

set(HFV_CONFIG_PROTO_SOURCES)
set(HFV_CONFIG_PROTO_FILES)
foreach(stem ${HFV_CONFIG_PROTOS})
  list(APPEND HFV_CONFIG_PROTO_FILES ${HFV_CONFIG_PROTO_ROOT}/hfv/${stem}.proto)
endforeach()
foreach(stem ${HFV_CONFIG_PROTOS})
  set(outs ${HFV_CONFIG_GEN}/hfv/${stem}.pb.h ${HFV_CONFIG_GEN}/hfv/${stem}.pb.cc)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${HFV_CONFIG_GEN}
    COMMAND protobuf::protoc --cpp_out=${HFV_CONFIG_GEN} -I ${HFV_CONFIG_PROTO_ROOT} -I ${Protobuf_INCLUDE_DIRS}
            ${HFV_CONFIG_PROTO_ROOT}/hfv/${stem}.proto
    DEPENDS ${HFV_CONFIG_PROTO_FILES} protobuf::protoc
    COMMENT "protoc hfv/${stem}.proto"
    VERBATIM)
  list(APPEND HFV_CONFIG_PROTO_SOURCES ${outs})
endforeach()

# Generated code: no project warnings (docs/METHOD.md §Tests).
add_library(hfv_config_proto STATIC ${HFV_CONFIG_PROTO_SOURCES})
target_compile_options(hfv_config_proto PRIVATE -w)
target_include_directories(hfv_config_proto SYSTEM PUBLIC ${HFV_CONFIG_GEN})
target_link_libraries(hfv_config_proto PUBLIC protobuf::libprotobuf)

hfv_add_library(hfv_config
  SOURCES config.cpp system_config.cpp
  DEPS hfv_config_proto hfv_frames hfv_surface Eigen3::Eigen protobuf::libprotobuf)

hfv_add_test(config_test SOURCES config_test.cpp DEPS hfv_config)
