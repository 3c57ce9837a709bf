# (filled in by the ik library)
