"""Replaying a plan on the true hybrid system under many parameter samples at once."""
