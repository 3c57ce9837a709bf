hfv_add_library(hfv_surface SOURCES surface.cpp DEPS hfv_frames)
hfv_add_test(surface_test SOURCES surface_test.cpp DEPS hfv_surface)
