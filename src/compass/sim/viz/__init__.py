"""Pictures of the simulator: a diagnostic view, two simple policies and rollout videos.

- ``drawing``: the top-down map of one env (``TopDownMap``, ``map_background``) and the
  diagnostic view ``render_view`` (camera RGB, depth, semantics and the map);
- ``scripted``: the ``Policy`` signature, ``scripted_policy`` (goal seeker on the route) and
  ``random_policy`` (smoothed noise);
- ``video``: ``VideoFrames``, ``record_video``, ``write_video`` and ``save_png``, written
  atomically (``compass.files.atomic_output``).
"""

from compass.sim.viz.drawing import TopDownMap, footprint_outline, map_background, render_view
from compass.sim.viz.scripted import Obs, Policy, random_policy, scripted_policy
from compass.sim.viz.video import (
    VideoFrames,
    record_video,
    rollout_frames,
    save_png,
    write_video,
)

__all__ = [
    "Obs",
    "Policy",
    "TopDownMap",
    "VideoFrames",
    "footprint_outline",
    "map_background",
    "random_policy",
    "record_video",
    "render_view",
    "rollout_frames",
    "save_png",
    "scripted_policy",
    "write_video",
]
