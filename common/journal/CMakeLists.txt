# Journal library: the supervisor's append-only record file and atomic snapshot (protobuf records, CRC-32
# framing with zlib's CRC, fsync). Depends on protobuf and zlib.
set(HFV_JOURNAL_PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto)
set(HFV_JOURNAL_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(HFV_JOURNAL_PROTO ${HFV_JOURNAL_PROTO_ROOT}/hfv/journal/journal.proto)
set(HFV_JOURNAL_PROTO_OUTS ${HFV_JOURNAL_GEN}/hfv/journal/journal.pb.h ${HFV_JOURNAL_GEN}/hfv/journal/journal.pb.cc)
add_custom_command(
  OUTPUT ${HFV_JOURNAL_PROTO_OUTS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${HFV_JOURNAL_GEN}
  COMMAND protobuf::protoc --cpp_out=${HFV_JOURNAL_GEN} -I ${HFV_JOURNAL_PROTO_ROOT} ${HFV_JOURNAL_PROTO}
  DEPENDS ${HFV_JOURNAL_PROTO} protobuf::protoc
  COMMENT "protoc hfv/journal/journal.proto"
  VERBATIM)

# Generated code: no project warnings (docs/METHOD.md §Tests).
add_library(hfv_journal_proto STATIC ${HFV_JOURNAL_PROTO_OUTS})
target_compile_options(hfv_journal_proto PRIVATE -w)
target_include_directories(hfv_journal_proto SYSTEM PUBLIC ${HFV_JOURNAL_GEN})
target_link_libraries(hfv_journal_proto PUBLIC protobuf::libprotobuf)

hfv_add_library(hfv_journal SOURCES crc32.cpp journal.cpp DEPS hfv_journal_proto ZLIB::ZLIB)

hfv_add_test(journal_test SOURCES journal_test.cpp DEPS hfv_journal)
