"""COMPASS on a laptop: cross-embodiment mobility, CPU first."""

__version__ = "0.1.0"
