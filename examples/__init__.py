"""Example problems (JSON, the built-in problems) and demo scripts."""
