# Force library: the F/T sensor model and conditioning of hfv-force (tare, low-pass, health, contact), and its
# parameters from the system config. Eigen and the config schema only, no Fast DDS.
hfv_add_library(hfv_force SOURCES sensor_model.cpp sensor_fault.cpp conditioner.cpp force_chain.cpp DEPS hfv_config Eigen3::Eigen)

hfv_add_test(force_test SOURCES force_test.cpp alloc_counter.cpp DEPS hfv_force)

hfv_add_bench(force_bench SOURCES force_bench.cpp DEPS hfv_force)
