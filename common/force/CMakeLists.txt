# Force library: the F/T sensor model and conditioning of hfv-force (tare, low-pass, health, contact). Eigen only:
# no config schema (its parameters from the config: common/model/force_params.hpp), no Fast DDS.
hfv_add_library(hfv_force SOURCES sensor_model.cpp sensor_fault.cpp conditioner.cpp force_chain.cpp DEPS Eigen3::Eigen)

# The tests and the bench build their parameters from the shipped configs through hfv_model.
hfv_add_test(force_test SOURCES force_test.cpp alloc_counter.cpp DEPS hfv_force hfv_model)

hfv_add_bench(force_bench SOURCES force_bench.cpp DEPS hfv_force hfv_model)
