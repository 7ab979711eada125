"""``compass.models.residual``: the residual actor-critic's parts."""

from __future__ import annotations

import torch

from compass.models.residual import min_pool


def test_depth_critic_pools_to_the_nearest_obstacle():
    depth = torch.full((2, 1, 6, 8), 20.0)
    depth[0, 0, 1, 2] = 0.7  # one near pixel in block (0, 0) of env 0
    depth[1, 0, 5, 7] = 3.0  # last (partial) block row and column of env 1
    pooled = min_pool(depth, 4)
    assert pooled.shape == (2, 1, 2, 2)
    expected = torch.full((2, 1, 2, 2), 20.0)
    expected[0, 0, 0, 0], expected[1, 0, 1, 1] = 0.7, 3.0
    assert torch.equal(pooled, expected)
    assert torch.equal(min_pool(depth, 1), depth)
