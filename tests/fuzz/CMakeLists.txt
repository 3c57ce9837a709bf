# Fuzz targets (docs/FUZZING.md). With HFV_FUZZ (clang-14, deploy/fuzz): libFuzzer executables fuzz_<target>
# and fuzz_make_seeds. Without: one replay test per target that runs its committed corpus and regression inputs
# through the same LLVMFuzzerTestOneInput in the normal build.
set(HFV_FUZZ_TARGETS wire config journal mcap)
set(HFV_FUZZ_DEPS_wire hfv_dds_decode hfv_mcap fastrtps)
set(HFV_FUZZ_DEPS_config hfv_config)
set(HFV_FUZZ_DEPS_journal hfv_journal)
set(HFV_FUZZ_DEPS_mcap hfv_mcap)

foreach(target ${HFV_FUZZ_TARGETS})
  if(HFV_FUZZ)
    add_executable(fuzz_${target} ${target}_fuzz.cpp)
    target_link_libraries(fuzz_${target} PRIVATE ${HFV_FUZZ_DEPS_${target}})
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    hfv_target_defaults(fuzz_${target})
    set(exe fuzz_${target})
  else()
    hfv_add_test(fuzz_${target}_replay SOURCES ${target}_fuzz.cpp replay_test.cpp DEPS ${HFV_FUZZ_DEPS_${target}})
    target_compile_definitions(fuzz_${target}_replay PRIVATE HFV_FUZZ_TARGET="${target}")
    set(exe fuzz_${target}_replay)
  endif()
  target_compile_definitions(${exe} PRIVATE HFV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()

if(HFV_FUZZ)
  add_executable(fuzz_make_seeds make_seeds.cpp)
  target_link_libraries(fuzz_make_seeds PRIVATE hfv_dds_decode hfv_journal hfv_mcap fastrtps)
  hfv_target_defaults(fuzz_make_seeds)
endif()
