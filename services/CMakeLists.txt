# Service processes (hfv-<name>): one folder each, added by the service issues.
add_subdirectory(sim)
add_subdirectory(ik)
add_subdirectory(controller)
add_subdirectory(force)
add_subdirectory(record)
add_subdirectory(replay)
add_subdirectory(monitor)
