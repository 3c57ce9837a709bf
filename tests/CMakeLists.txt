# Multi-process integration tests: each runs alone (RESOURCE_LOCK) on its own DDS domain id, inside a private
# network namespace (MISSION §8, §10).
set(HFV_NETNS ${CMAKE_CURRENT_SOURCE_DIR}/integration/netns_run.sh)

# hfv_add_netns_test(<name> <domain id> SOURCES ... DEPS ... [ARGS ...]): a test binary run as
# `netns_run.sh <binary> --domain <id> [ARGS...]`, label integration, serialised with every other process test.
function(hfv_add_netns_test name domain)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;ARGS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest)
  hfv_target_defaults(${name})
  add_test(NAME ${name} COMMAND ${HFV_NETNS} $<TARGET_FILE:${name}> --domain ${domain} ${ARG_ARGS}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES LABELS integration TIMEOUT 180 RESOURCE_LOCK hfv_processes)
endfunction()

# Domain ids: each test owns a block of 5 starting at the id given here.
hfv_add_netns_test(dds_roundtrip_test 11 SOURCES integration/dds_roundtrip_test.cpp DEPS hfv_dds)
hfv_add_netns_test(dds_malformed_test 20 SOURCES integration/dds_malformed_test.cpp DEPS hfv_dds)
hfv_add_netns_test(supervisor_process_test 60 SOURCES integration/supervisor_process_test.cpp
  DEPS hfv_dds hfv_config hfv_journal ARGS --supervisor $<TARGET_FILE:hfv-supervisor>)
add_dependencies(supervisor_process_test hfv-supervisor)
