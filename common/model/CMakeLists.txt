# Model library: builds the libraries' parameter structs (kinematic chains, camera, laws, IK, scene geometry, the
# force chain, the supervisor's task machine, the feature extractor) from the validated system config, so that
# every service reads the same values. Those libraries do not depend on the config schema; this one depends on them,
# never the reverse.
hfv_add_library(hfv_model SOURCES model.cpp force_params.cpp supervisor_params.cpp extractor_params.cpp ecm_params.cpp
                DEPS hfv_config hfv_surface hfv_kinematics hfv_ik hfv_camera hfv_control hfv_force hfv_supervisor
                     hfv_vision hfv_ecm)

hfv_add_test(model_test SOURCES model_test.cpp DEPS hfv_model LABELS unit)
