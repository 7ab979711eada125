"""Scenes: sets of boxes with a semantic class, and the procedural scene families.

- ``builder``: ``Scene`` (boxes inside rectangular bounds) and ``SceneBuilder``, through
  which every scene is made (walls around the bounds and the floor added);
- ``furniture``: the ``add_*`` helpers that place racks, pallets, walls with doors, desks,
  chairs, benches, beds and clutter on a builder;
- ``families``: the families ``rng -> Scene`` by name (``SCENE_FAMILIES``), the evaluation
  families and ``make_scene`` (a family name or a scene/ROS map path);
- ``files``: scenes from a YAML/JSON box list and the largest scene the simulator takes.

ROS ``map_server`` maps load in ``compass.sim.rosmap``.
"""

from compass.sim.scenes.builder import Scene, SceneBuilder
from compass.sim.scenes.families import EVAL_FAMILIES, HELD_OUT_FAMILIES, SCENE_FAMILIES, make_scene
from compass.sim.scenes.files import MAX_SCENE_SIDE, check_scene_size, load_scene_file, scene_from_dict

__all__ = [
    "EVAL_FAMILIES",
    "HELD_OUT_FAMILIES",
    "MAX_SCENE_SIDE",
    "SCENE_FAMILIES",
    "Scene",
    "SceneBuilder",
    "check_scene_size",
    "load_scene_file",
    "make_scene",
    "scene_from_dict",
]
