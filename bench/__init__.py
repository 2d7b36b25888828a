"""Benchmarks: ``python -m bench <name> [--quick]``; the last output line is one JSON object."""
