"""The base layer: atomic file output and JSON input, size limits, BLAS threads, worker pools.

Imports nothing else of the package; everything else may import it.
"""
