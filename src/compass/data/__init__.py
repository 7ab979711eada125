"""Datasets: teacher demonstrations and specialist rollouts (HDF5)."""
