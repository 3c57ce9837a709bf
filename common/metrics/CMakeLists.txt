# MISSION §9 figures of a run, from ground truth (no DDS): used by hfv-evaluate and the end-to-end test.
hfv_add_library(hfv_metrics SOURCES run_metrics.cpp DEPS hfv_config_proto hfv_frames protobuf::libprotobuf)
hfv_add_test(metrics_test SOURCES metrics_test.cpp DEPS hfv_metrics)
