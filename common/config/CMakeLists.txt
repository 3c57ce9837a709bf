# Config library: protobuf schemas (proto/hfv/config/*.proto, compiled by protoc into the build tree at build
# time) and the text-format loader with validation. Depends on protobuf and Eigen, never on Fast DDS.
# Paths under proto/ without ".proto": the configs (hfv_config_proto), and the run summary that deploy/demo writes
# (hfv_report_proto, on its own: the libraries that produce or read a summary need not link the config schema).
hfv_protoc(hfv_config_proto ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto
  PROTOS hfv/config/options hfv/config/geometry hfv/config/system)
hfv_protoc(hfv_report_proto ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto PROTOS hfv/report/summary)

hfv_add_library(hfv_config
  SOURCES config.cpp system_config.cpp
  DEPS hfv_config_proto hfv_frames hfv_surface Eigen3::Eigen protobuf::libprotobuf)

hfv_add_test(config_test SOURCES config_test.cpp DEPS hfv_config)
