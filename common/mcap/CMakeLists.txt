# MCAP files (writer, reader, CRC-32) and the OMG IDL model for their schemas and CDR payloads. Pure C++: no
# Fast DDS, no generated types.
hfv_add_library(hfv_mcap SOURCES crc32.cpp mcap.cpp omgidl.cpp)
hfv_add_test(mcap_test SOURCES mcap_test.cpp DEPS hfv_mcap)
