# Central build options of hfv: language standard, warnings, compile_commands, and the helpers that add a
# library, a test, a benchmark or generated protobuf code.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  # Optimised, with assertions on (no -DNDEBUG): what deploy/test builds.
  set(CMAKE_BUILD_TYPE RelWithAsserts CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELWITHASSERTS "-O2 -g1" CACHE STRING "Optimised build with assertions" FORCE)

option(HFV_WERROR "Treat warnings of project code as errors" OFF)

# Fuzz build (deploy/fuzz, docs/FUZZING.md): clang-14 only, its own build directory; builds the fuzz targets
# and the libraries they need, everything (generated code too) instrumented for libFuzzer, ASan and UBSan.
option(HFV_FUZZ "Build only the libFuzzer targets of tests/fuzz (clang)" OFF)
if(HFV_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HFV_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  # -O1: quicker to build (part of the CI time) and what libFuzzer's documentation suggests.
  set(CMAKE_CXX_FLAGS_RELWITHASSERTS "-O1 -g1" CACHE STRING "Optimised build with assertions" FORCE)
  set(HFV_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_compile_options(-fsanitize=fuzzer-no-link ${HFV_SANITIZERS})
  add_link_options(${HFV_SANITIZERS})
endif()

# Warnings for project code; generated code (idl/) does not get them.
set(HFV_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-deprecated-declarations)
if(HFV_WERROR)
  list(APPEND HFV_WARNINGS -Werror)
endif()

# hfv_target_defaults(<target>): warnings and include root for a project target.
function(hfv_target_defaults target)
  target_compile_options(${target} PRIVATE ${HFV_WARNINGS})
endfunction()

# hfv_add_library(<name> SOURCES ... DEPS ...): a static library of common/ with public include root common/.
function(hfv_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/common)
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  hfv_target_defaults(${name})
endfunction()

# hfv_add_test(<name> SOURCES ... DEPS ... [LABELS ...] [LOCK] [TIMEOUT s]): a GoogleTest executable run by ctest.
# LOCK serialises tests that start processes (docs/METHOD.md §Tests: one at a time, each on its own DDS domain).
function(hfv_add_test name)
  if(HFV_FUZZ)
    return()  # the fuzz build has no unit tests
  endif()
  cmake_parse_arguments(ARG "LOCK" "TIMEOUT" "SOURCES;DEPS;LABELS;ARGS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  hfv_target_defaults(${name})
  add_test(NAME ${name} COMMAND ${name} ${ARG_ARGS} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT})
  if(ARG_LOCK)
    set_tests_properties(${name} PROPERTIES RESOURCE_LOCK hfv_processes)
  endif()
endfunction()

# hfv_add_bench(<name> SOURCES ... DEPS ...): a Google Benchmark executable, run by ctest with label bench
# (numbers only, never a pass/fail figure) from the source root. Not built by the fuzz build.
function(hfv_add_bench name)
  if(HFV_FUZZ)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  find_package(benchmark REQUIRED)
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  hfv_target_defaults(${name})
  add_test(NAME ${name} COMMAND ${name} --benchmark_min_time=0.2 WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES LABELS bench)
endfunction()

# hfv_protoc(<target> ROOT <dir> PROTOS <path> ...): compiles each <dir>/<path>.proto (path without ".proto", e.g.
# hfv/journal/journal) with protoc into gen/ of the current build folder at build time, and makes the static
# library <target> of the generated C++ (public include root gen/, linking protobuf; generated code gets no
# project warnings, docs/METHOD.md §Tests). Each file is compiled again when any proto of the call changes (they
# may import one another); imports resolve against <dir> and protobuf's own include folder.
function(hfv_protoc target)
  cmake_parse_arguments(ARG "" "ROOT" "PROTOS" ${ARGN})
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
  set(proto_files)
  foreach(path ${ARG_PROTOS})
    list(APPEND proto_files ${ARG_ROOT}/${path}.proto)
  endforeach()
  set(sources)
  foreach(path ${ARG_PROTOS})
    set(outs ${gen}/${path}.pb.h ${gen}/${path}.pb.cc)
    add_custom_command(
      OUTPUT ${outs}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${gen}
      COMMAND protobuf::protoc --cpp_out=${gen} -I ${ARG_ROOT} -I ${Protobuf_INCLUDE_DIRS} ${ARG_ROOT}/${path}.proto
      DEPENDS ${proto_files} protobuf::protoc
      COMMENT "protoc ${path}.proto"
      VERBATIM)
    list(APPEND sources ${outs})
  endforeach()
  add_library(${target} STATIC ${sources})
  target_compile_options(${target} PRIVATE -w)
  target_include_directories(${target} SYSTEM PUBLIC ${gen})
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf)
endfunction()
