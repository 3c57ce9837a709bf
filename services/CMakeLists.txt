# Service processes (hfv-<name>): one folder each, added by the service issues.
add_subdirectory(sim)
add_subdirectory(supervisor)
