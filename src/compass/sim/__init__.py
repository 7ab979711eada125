"""Batched navigation simulator: scenes, ray-cast camera, embodiments, vector env."""
