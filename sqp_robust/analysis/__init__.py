"""What is done with plans: Monte Carlo replay, sampling, predictions against the truth, sweeps."""
