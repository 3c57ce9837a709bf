# Multi-process integration tests: each runs alone (RESOURCE_LOCK) on its own DDS domain id, inside a private
# network namespace (MISSION §8, §10).
set(HFV_NETNS ${CMAKE_CURRENT_SOURCE_DIR}/integration/netns_run.sh)

add_executable(dds_roundtrip_test integration/dds_roundtrip_test.cpp)
target_link_libraries(dds_roundtrip_test PRIVATE hfv_dds GTest::gtest)
hfv_target_defaults(dds_roundtrip_test)
add_test(NAME dds_roundtrip_test COMMAND ${HFV_NETNS} $<TARGET_FILE:dds_roundtrip_test> --domain 11
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(dds_roundtrip_test PROPERTIES LABELS integration TIMEOUT 180 RESOURCE_LOCK hfv_processes)
