"""Closed-loop experiments over curated datasets: the sweep runner, its statistics and figures."""
