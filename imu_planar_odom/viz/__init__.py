"""
Plots of trajectories, speed and heading (matplotlib, imported lazily, no display).

- :mod:`.plots`: the paper's figures 4-9 for our tracks;
- :mod:`.accuracy`: the demo's accuracy table, as Markdown.
"""
