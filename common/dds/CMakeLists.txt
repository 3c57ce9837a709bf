# (filled in by the dds library)
