# Test support: the allocation counter of the real-time checks (interposes malloc and its kin: tests only).
hfv_add_library(hfv_alloc_count SOURCES alloc_count.cpp DEPS)
