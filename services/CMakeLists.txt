# Service processes (hfv-<name>): one folder each, added by the service issues.
