"""Trajectory optimization of steps (the optimal-control problem and its solution)."""
