"""Benchmarks: scripts and notebooks that measure markeropt (run from the repository root)."""
