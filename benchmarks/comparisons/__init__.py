"""Benchmarks: comparisons (see benchmarks/__init__.py)."""
