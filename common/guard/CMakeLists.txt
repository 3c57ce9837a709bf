# The joint-command guard (validation, counting, the watchdog's latch-once hold) and the force guard's depth rule:
# pure, no Bullet and no DDS; used by hfv-sim's World.
hfv_add_library(hfv_guard SOURCES command_guard.cpp DEPS hfv_kinematics)
hfv_add_test(command_guard_test SOURCES command_guard_test.cpp DEPS hfv_guard)
