# MCAP files (writer, reader, CRC-32, zstd chunks via libzstd) and the OMG IDL model for their schemas and CDR payloads. Pure C++: no
# Fast DDS, no generated types.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
hfv_add_library(hfv_mcap SOURCES crc32.cpp mcap.cpp omgidl.cpp DEPS PkgConfig::ZSTD)
hfv_add_test(mcap_test SOURCES mcap_test.cpp DEPS hfv_mcap)
