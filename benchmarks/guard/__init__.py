"""Benchmarks: guard (see benchmarks/__init__.py)."""
