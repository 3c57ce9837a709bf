# (filled in by the config library)
