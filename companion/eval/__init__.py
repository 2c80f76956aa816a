"""Offline evaluation: the paper's scenarios, Monte Carlo, metrics, plots, reports."""
