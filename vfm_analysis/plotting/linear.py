"""Plots (linear)."""

__all__: list[str] = []
