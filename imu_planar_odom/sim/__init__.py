"""Synthetic phone recordings with exact ground truth (the paper's experiments, simulated)."""
