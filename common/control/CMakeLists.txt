# (filled in by the control library)
