cmake_minimum_required(VERSION 3.22)
project(hfv VERSION 0.1.0 LANGUAGES CXX)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(HfvOptions)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)  # CRC-32 of the journal and MCAP files
find_package(nlohmann_json 3 REQUIRED)  # hfv-foxglove's JSON, and the tests that read it
find_package(OpenSSL REQUIRED COMPONENTS Crypto)  # the services' session key cache (services/session_key_cache.cpp)

if(HFV_FUZZ)
  # Only the fuzz targets and the libraries under them (common/CMakeLists.txt picks those).
  add_subdirectory(idl)
  add_subdirectory(common)
  add_subdirectory(tests/fuzz)
  return()
endif()

find_package(GTest REQUIRED)
enable_testing()

add_subdirectory(idl)
add_subdirectory(common)
add_subdirectory(services)
add_subdirectory(tests)
add_subdirectory(tests/fuzz)
