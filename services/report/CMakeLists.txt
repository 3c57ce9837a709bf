# hfv-report: an HTML run report (gnuplot figures, OpenCV snapshots) from a run folder's recording, summary and
# config. Decodes the recording with the generated wire types; links no DDS participant code.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(hfv_report STATIC report.cpp recording.cpp plots.cpp html.cpp)
target_include_directories(hfv_report PUBLIC ${PROJECT_SOURCE_DIR}/services)
target_include_directories(hfv_report SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(hfv_report PUBLIC hfv_enums hfv_mcap hfv_msgs hfv_dds_decode hfv_config hfv_model hfv_report_proto ${OpenCV_LIBS})
hfv_target_defaults(hfv_report)

add_executable(hfv-report main.cpp)
target_link_libraries(hfv-report PRIVATE hfv_report)
hfv_target_defaults(hfv-report)
