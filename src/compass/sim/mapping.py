"""The building's map versus the world: planner maps that miss or misplace movable objects.

A real robot plans on a map made some time ago; pallets, carts, chairs and people have
moved since. ``planner_scene`` makes that map from a scene: static structure (walls, racks
and shelves, fixed furniture) is always on it; each movable object (``Scene.movable``) is,
with probability ``mismatch``, *unmapped*: either absent from the map or drawn where it
used to be (displaced 0.5-1.5 m). ``mismatch = 0`` gives the true map (the oracle).

``MAP_MISMATCH`` holds the per-family defaults used when ``SimCfg.map_mismatch`` is None.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from compass.sim.scenes import Scene

DEFAULT_MAP_MISMATCH = 0.8
"""Share of movable objects a map misses or misplaces, for families not in ``MAP_MISMATCH``."""

MAP_MISMATCH: dict[str, float] = {
    "warehouse_single_rack": 0.8,
    "warehouse_multi_rack": 0.8,
    "office": 0.9,
    "combined": 0.9,
    "hospital": 0.8,
    "lab": 0.8,
    "detour": 1.0,  # the learner test's box is never where the map has it
}
"""Default map mismatch per scene family (file scenes use ``DEFAULT_MAP_MISMATCH``)."""

DISPLACEMENT_M = (0.5, 1.5)
"""How far a misplaced object's mapped position is from where it stands, metres."""


def default_mismatch(scene: Scene) -> float:
    """The family default for ``scene`` (by its name)."""
    return MAP_MISMATCH.get(scene.name, DEFAULT_MAP_MISMATCH)


def check_mismatch(value: float) -> float:
    """``value`` if it is a share in [0, 1]; a one-line ``ValueError`` otherwise."""
    if not (isinstance(value, int | float) and np.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"map_mismatch must be a share in [0, 1] (0 = the true map), got {value!r}")
    return float(value)


def planner_scene(scene: Scene, mismatch: float, rng: np.random.Generator) -> tuple[Scene, np.ndarray]:
    """The map's version of ``scene`` and the ids of its unmapped objects (absent or displaced).

    Every movable object draws the same number of random values whatever the outcome, so
    the map of one object does not depend on the others' (deterministic by ``rng``'s seed).
    """
    check_mismatch(mismatch)
    ids = scene.object_ids
    objects = np.unique(ids[ids >= 0])
    if mismatch == 0.0 or objects.size == 0:
        return scene, np.empty(0, dtype=np.int32)
    draws = rng.random((objects.size, 4))
    unmapped = draws[:, 0] < mismatch
    absent = unmapped & (draws[:, 1] < 0.5)
    displaced = unmapped & ~absent
    keep = np.ones(scene.num_boxes, dtype=bool)
    centers = scene.centers.copy()
    lo, hi = DISPLACEMENT_M
    for k, obj in enumerate(objects):
        boxes = ids == obj
        if absent[k]:
            keep &= ~boxes
        elif displaced[k]:
            d = lo + (hi - lo) * draws[k, 2]
            a = 2.0 * np.pi * draws[k, 3]
            centers[boxes, 0] += d * np.cos(a)
            centers[boxes, 1] += d * np.sin(a)
    mapped = replace(
        scene,
        centers=centers[keep],
        sizes=scene.sizes[keep],
        yaws=scene.yaws[keep],
        classes=scene.classes[keep],
        colors=scene.colors[keep],
        movable=ids[keep],
    )
    return mapped, objects[unmapped].astype(np.int32)
