"""Semantic classes of the simulator's label image (uint8), with their base colours."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class SemanticClass(IntEnum):
    """Label values written into the semantic image."""

    OTHER = 0
    """Nothing hit within 20 m (sky, far space) or unclassified."""
    FLOOR = 1
    WALL = 2
    RACK = 3
    """Rack posts and shelf boards."""
    BOX = 4
    """Pallets, boxes and crates."""
    LOW_OBSTACLE = 5
    """Cones, bins, low clutter."""
    FURNITURE = 6
    """Desks, chairs, cabinets, beds, benches."""
    PERSON_CART = 7
    """People, carts, trolleys, wheelchairs."""


NUM_CLASSES = len(SemanticClass)

CLASS_COLORS = np.array(
    [
        [0.70, 0.78, 0.86],  # other / sky
        [0.55, 0.55, 0.52],  # floor
        [0.85, 0.83, 0.78],  # wall
        [0.20, 0.35, 0.75],  # rack (blue uprights)
        [0.72, 0.55, 0.33],  # box / pallet (cardboard)
        [0.95, 0.50, 0.10],  # low obstacle (safety orange)
        [0.45, 0.30, 0.20],  # furniture (wood)
        [0.80, 0.20, 0.25],  # person / cart
    ],
    dtype=np.float32,
)
"""Base RGB colour per class in [0, 1]; per box and per episode it is varied."""

PALETTE = (CLASS_COLORS * 255).astype(np.uint8)
"""Display colours for label images."""
