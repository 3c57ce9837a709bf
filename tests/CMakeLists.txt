# Multi-process integration tests.
