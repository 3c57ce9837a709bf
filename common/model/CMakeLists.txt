# Model library: builds the libraries' parameter structs (kinematic chains, camera, laws, IK, scene geometry)
# from the validated system config, so that every service reads the same values.
hfv_add_library(hfv_model SOURCES model.cpp DEPS hfv_config hfv_surface hfv_kinematics hfv_ik hfv_camera hfv_control)

hfv_add_test(model_test SOURCES model_test.cpp DEPS hfv_model LABELS unit)
