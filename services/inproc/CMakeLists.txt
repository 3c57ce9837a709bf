# hfv-inproc: every service of the lockstep loop on a thread of one process, meeting on the in-process bus.
add_executable(hfv-inproc main.cpp)
target_link_libraries(hfv-inproc PRIVATE hfv_sim_service hfv_camera_service hfv_force_service
                      hfv_controller_service hfv_ik_service hfv_supervisor_service hfv_ecm_service
                      hfv_evaluate_service hfv_record_service)
hfv_target_defaults(hfv-inproc)
