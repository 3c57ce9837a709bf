# Libraries shared by the services. None depends on Fast DDS or on generated types except dds/ and service/.
add_subdirectory(frames)
add_subdirectory(kinematics)
add_subdirectory(ik)
add_subdirectory(camera)
add_subdirectory(control)
add_subdirectory(config)
add_subdirectory(dds)
add_subdirectory(service)
