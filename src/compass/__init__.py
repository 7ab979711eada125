"""COMPASS on a laptop: cross-embodiment mobility, CPU first."""

import os as _os

# Thread pools that wait must sleep, not spin: a spinning OpenMP pool (PyTorch's, numba's)
# takes the cores another process needs, which made two ``compass`` runs on 2 cores about
# 10x slower each instead of 2x. OpenMP reads these when it loads (with torch), so they are
# set here, before anything imports torch; a value the user set wins. See compass.threads.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
_os.environ.setdefault("KMP_BLOCKTIME", "0")

__version__ = "0.1.0"
