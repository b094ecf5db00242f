"""Plots of trajectories, speed and heading (matplotlib, imported lazily, no display)."""
