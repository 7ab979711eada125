"""``compass.data.specialists``: a specialist's episodes recorded for distillation."""

from __future__ import annotations

import numpy as np

from compass.data.specialists import load_specialist_data
from tests.conftest import TINY


def test_a_specialist_dataset_holds_its_episodes_with_p_hat_and_action_spread(tiny_specialist_data):
    arrays, attrs = load_specialist_data(tiny_specialist_data / "h1.h5")
    assert attrs["embodiment"] == "h1" and int(attrs["episodes"]) == 3
    assert arrays["p_hat"].shape[1] == TINY.policy_dim + 2 and arrays["action"].shape[1] == 3
    assert (arrays["action_std"] > 0).all() and arrays["done"].sum() == 3
    # episodes are contiguous runs of frames, each closed by its one done flag and carrying
    # its outcome on every step
    episode, ends = arrays["episode"], np.flatnonzero(arrays["done"])
    assert len(np.unique(episode)) == 3 and ends[-1] == len(episode) - 1
    assert np.array_equal(ends[:-1], np.flatnonzero(np.diff(episode) != 0))
    for k in np.unique(episode):
        rows = episode == k
        assert len(set(arrays["success"][rows])) == 1 and len(set(arrays["fall"][rows])) == 1
