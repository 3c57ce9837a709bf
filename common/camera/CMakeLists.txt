# (filled in by the camera library)
