# Force library: the F/T sensor model and conditioning of hfv-force (tare, low-pass, health, contact), and its
# parameters from the system config. Eigen and the config schema only, no Fast DDS.
hfv_add_library(hfv_force SOURCES sensor_model.cpp sensor_fault.cpp conditioner.cpp force_chain.cpp DEPS hfv_config Eigen3::Eigen)

hfv_add_test(force_test SOURCES force_test.cpp alloc_counter.cpp DEPS hfv_force)

find_package(benchmark REQUIRED)
add_executable(force_bench force_bench.cpp)
target_link_libraries(force_bench PRIVATE hfv_force benchmark::benchmark)
hfv_target_defaults(force_bench)
add_test(NAME force_bench COMMAND force_bench --benchmark_min_time=0.2 WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(force_bench PROPERTIES LABELS bench)
