# Service processes (hfv-<name>): one folder each, added by the service issues.

# hfv_add_service(NAME <name> ENTRY <Function> SOURCES ... DEPS ...): a service of the loop as the library
# hfv_<name>_service (its main.cpp, whose entry point hfv::services::<Function> is declared in entry.hpp, and its
# node), which hfv-inproc links as well, and the executable hfv-<name>, whose main() calls the entry point and which
# answers getpid() and syscall(SYS_gettid) from memory (syscall_cache.cpp) and derives each DDS Security session key
# once per session and thread (session_key_cache.cpp).
set(HFV_SERVICE_PROCESS_SOURCES ${PROJECT_SOURCE_DIR}/services/syscall_cache.cpp
    ${PROJECT_SOURCE_DIR}/services/session_key_cache.cpp)
function(hfv_add_service)
  cmake_parse_arguments(S "" "NAME;ENTRY" "SOURCES;DEPS" ${ARGN})
  add_library(hfv_${S_NAME}_service STATIC ${S_SOURCES})
  target_include_directories(hfv_${S_NAME}_service PUBLIC ${PROJECT_SOURCE_DIR}/services)
  target_link_libraries(hfv_${S_NAME}_service PUBLIC ${S_DEPS})
  hfv_target_defaults(hfv_${S_NAME}_service)
  add_executable(hfv-${S_NAME} ${PROJECT_SOURCE_DIR}/services/entry_main.cpp ${HFV_SERVICE_PROCESS_SOURCES})
  target_compile_definitions(hfv-${S_NAME} PRIVATE HFV_SERVICE_ENTRY=${S_ENTRY})
  target_link_libraries(hfv-${S_NAME} PRIVATE hfv_${S_NAME}_service OpenSSL::Crypto ${CMAKE_DL_LIBS})
  hfv_target_defaults(hfv-${S_NAME})
endfunction()

hfv_add_test(syscall_cache_test SOURCES syscall_cache_test.cpp syscall_cache.cpp)
hfv_add_test(session_key_cache_test SOURCES session_key_cache_test.cpp session_key_cache.cpp
             DEPS fastrtps OpenSSL::Crypto ${CMAKE_DL_LIBS})

add_subdirectory(sim)
add_subdirectory(ik)
add_subdirectory(ecm)
add_subdirectory(controller)
add_subdirectory(force)
add_subdirectory(evaluate)
add_subdirectory(config_tool)
add_subdirectory(supervisor)
add_subdirectory(camera)
add_subdirectory(record)
add_subdirectory(replay)
add_subdirectory(monitor)
add_subdirectory(report)
add_subdirectory(foxglove)
add_subdirectory(inproc)
