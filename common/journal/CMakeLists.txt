# Journal library: the supervisor's append-only record file and atomic snapshot (protobuf records, CRC-32
# framing with zlib's CRC, fsync). Depends on protobuf and zlib.
hfv_protoc(hfv_journal_proto ROOT ${CMAKE_CURRENT_SOURCE_DIR}/proto PROTOS hfv/journal/journal)

hfv_add_library(hfv_journal SOURCES crc32.cpp journal.cpp DEPS hfv_journal_proto ZLIB::ZLIB)

hfv_add_test(journal_test SOURCES journal_test.cpp DEPS hfv_journal)
