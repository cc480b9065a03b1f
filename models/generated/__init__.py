"""Generated NumPy modules, one per model. Never edit by hand: `sqp-robust codegen` writes them."""
