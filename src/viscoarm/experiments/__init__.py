"""Experiments: trajectories, closed-loop runner, sweeps, metrics."""
