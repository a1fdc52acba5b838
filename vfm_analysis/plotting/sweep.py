"""Plots of parameter sweeps and Monte Carlo studies."""

__all__: list[str] = []
