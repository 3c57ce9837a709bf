# MCAP files (writer, reader, CRC-32, zstd chunks) and the OMG IDL model for their schemas and CDR payloads.
# Pure C++: no Fast DDS, no generated types; the CRC is zlib's, the chunk compression libzstd's.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
hfv_add_library(hfv_mcap SOURCES crc32.cpp mcap.cpp omgidl.cpp DEPS ZLIB::ZLIB PkgConfig::ZSTD)
hfv_add_test(mcap_test SOURCES mcap_test.cpp DEPS hfv_mcap)
# Both CRC-32 entry points (this one and common/journal's): values, chaining, no allocation.
hfv_add_test(crc32_test SOURCES crc32_test.cpp DEPS hfv_mcap hfv_journal hfv_alloc_count)

if(NOT HFV_FUZZ)
  # zlib's CRC-32 against the table implementations it replaced (label bench: numbers only).
  find_package(benchmark REQUIRED)
  add_executable(crc32_bench crc32_bench.cpp)
  target_link_libraries(crc32_bench PRIVATE hfv_mcap hfv_journal benchmark::benchmark)
  hfv_target_defaults(crc32_bench)
  add_test(NAME crc32_bench COMMAND crc32_bench --benchmark_min_time=0.2)
  set_tests_properties(crc32_bench PROPERTIES LABELS bench)
endif()
