"""Benchmarks: measured, reported, never asserted (run each with `python -m benchmarks.<name>`)."""
