"""Benchmarks: performance (see benchmarks/__init__.py)."""
