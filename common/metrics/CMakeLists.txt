# The bar's figures of a run, from ground truth on the true surface (no DDS): used by hfv-evaluate. Its output is
# the run summary (hfv_report_proto, printed as JSON by protobuf); no config schema.
hfv_add_library(hfv_metrics SOURCES run_metrics.cpp DEPS hfv_enums hfv_report_proto hfv_frames hfv_camera protobuf::libprotobuf)
hfv_add_test(metrics_test SOURCES metrics_test.cpp DEPS hfv_metrics)
# A latency histogram for a run's log (no dependencies): used by hfv-sim.
hfv_add_library(hfv_latency_histogram SOURCES latency_histogram.cpp)
hfv_add_test(latency_histogram_test SOURCES latency_histogram_test.cpp DEPS hfv_latency_histogram)
