# (filled in by the kinematics library)
