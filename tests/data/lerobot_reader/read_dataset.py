"""Read a LeRobot dataset with LeRobot's own reader and print what it saw as JSON.

Run by ``tests/data/test_lerobot.py`` in the separate reader venv (``make reader-venv``),
offline, with the torchvision stand-in on ``PYTHONPATH``:
``python read_dataset.py ROOT FRAME_INDEX...``.
"""

import json
import sys

import numpy as np
from ledataset.datasets.lerobot_dataset import LeRobotDataset

root, frames = sys.argv[1], [int(i) for i in sys.argv[2:]]
ds = LeRobotDataset("compass/export-test", root=root)
items = [ds[i] for i in frames]
actions = np.stack([ds.hf_dataset[i]["action"].numpy() for i in range(len(ds))])
print(
    json.dumps(
        {
            "num_episodes": ds.num_episodes,
            "num_frames": ds.num_frames,
            "fps": ds.fps,
            "robot_type": ds.meta.robot_type,
            "features": {k: {"dtype": v["dtype"], "shape": list(v["shape"])} for k, v in ds.features.items()},
            "video_backend": ds.video_backend,
            "actions": actions.tolist(),
            "tasks": [item["task"] for item in items],
            "episode_index": [int(item["episode_index"]) for item in items],
            "frames": [
                (item["observation.images.front"].numpy() * 255).round().tolist()
                for item in items
                if "observation.images.front" in item
            ],
            "state": [item["observation.state"].tolist() for item in items if "observation.state" in item],
            "latent": [item["observation.latent"].tolist() for item in items if "observation.latent" in item],
            "embodiment": [item["observation.embodiment"].tolist() for item in items],
        }
    )
)
