# The bar's figures of a run, from ground truth on the true surface (no DDS): used by hfv-evaluate. Its output is
# the run summary (hfv_report_proto, printed as JSON by protobuf); no config schema.
hfv_add_library(hfv_metrics SOURCES run_metrics.cpp DEPS hfv_enums hfv_report_proto hfv_frames hfv_camera protobuf::libprotobuf)
hfv_add_test(metrics_test SOURCES metrics_test.cpp DEPS hfv_metrics)
