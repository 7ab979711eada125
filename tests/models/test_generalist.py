"""``compass.models.generalist``: the distillation KL and the embodiment embeddings."""

from __future__ import annotations

import math

import pytest
import torch
import yaml

from compass.models.config import ONEHOT_DIM, PHYSICAL_DIM, GeneralistCfg
from compass.models.generalist import (
    Generalist,
    gaussian_kl,
    nearest_trained,
    onehot_embedding,
    physical_embedding,
)
from compass.sim.bodies import FEATURE_HI, FEATURE_LO
from compass.sim.embodiments import get_embodiment


def test_kl_against_hand_computed_values():
    # KL(N(0,1) || N(0,1)) = 0; KL(N(1,1) || N(0,1)) = 0.5; KL(N(0,1) || N(0,2)) = ln 2 + 1/8 - 1/2
    mu_t, s_t = torch.tensor([0.0, 1.0, 0.0]), torch.tensor([1.0, 1.0, 1.0])
    mu_s, s_s = torch.tensor([0.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 2.0])
    kl = gaussian_kl(mu_t, s_t, mu_s, s_s)
    assert torch.allclose(kl, torch.tensor([0.0, 0.5, math.log(2) + 0.125 - 0.5]), atol=1e-6)
    assert (gaussian_kl(mu_t, s_t * 0.1, mu_s + 0.3, s_s) >= 0).all()


def test_physical_embedding_of_a_yaml_robot(tmp_path):
    robot = {
        "name": "tall_wheels",
        "kind": "wheeled",
        "height": 1.5,
        "footprint": {"shape": "circle", "radius": 0.3},
        "camera": {"height": 1.2},
        "limits": {"vx_max": 1.0, "vy_max": 0.0, "wz_max": 1.0},
    }
    path = tmp_path / "tall.yaml"
    path.write_text(yaml.safe_dump(robot))
    e = physical_embedding(get_embodiment(str(path)))
    assert e.shape == (PHYSICAL_DIM,)
    # normalised by the body generator's fixed ranges: height in [0.3, 2.0] m
    lo, hi = FEATURE_LO[0], FEATURE_HI[0]
    assert (lo, hi) == (0.3, 2.0)
    assert e[0] == pytest.approx((1.5 - lo) / (hi - lo))
    assert e[10] == 0.0  # cannot fall
    assert bool(torch.isfinite(e).all()) and float(e.abs().max()) <= 1.5
    # different robots get different embeddings, similar robots similar ones
    h1, digit, carter = (physical_embedding(get_embodiment(n)) for n in ("h1", "digit", "carter"))
    assert torch.linalg.norm(h1 - digit) < torch.linalg.norm(h1 - carter)
    assert nearest_trained(get_embodiment("digit"), ["carter", "h1", "g1", "spot"]) in ("h1", "g1")
    one = onehot_embedding("digit", ["carter", "h1"], nearest="h1")
    assert one.shape == (ONEHOT_DIM,) and one.tolist()[:2] == [0.0, 1.0]
    with pytest.raises(ValueError, match="not trained on"):
        onehot_embedding("digit", ["carter", "h1"])


def test_an_every_layer_generalist_gives_e_to_each_layer():
    torch.manual_seed(0)
    first = Generalist(GeneralistCfg(input_dim=10, hidden=(8, 6)))
    every = Generalist(GeneralistCfg(input_dim=10, hidden=(8, 6), condition="every"))
    linears = [m for m in every.mlp if isinstance(m, torch.nn.Linear)]
    assert [m.in_features for m in linears] == [10 + PHYSICAL_DIM, 8 + PHYSICAL_DIM, 6 + PHYSICAL_DIM]
    assert [m.in_features for m in first.mlp if isinstance(m, torch.nn.Linear)] == [10 + PHYSICAL_DIM, 8, 6]
    p_hat, e = torch.randn(4, 10), torch.rand(PHYSICAL_DIM)
    for lin in linears[:-1]:  # only the output layer left: it alone must still see e
        torch.nn.init.zeros_(lin.weight)
        torch.nn.init.zeros_(lin.bias)
    mean, std = every(p_hat, e)
    assert mean.shape == std.shape == (4, 3)
    assert not torch.allclose(mean, every(p_hat, torch.zeros(PHYSICAL_DIM))[0])
    with pytest.raises(ValueError, match="condition"):
        GeneralistCfg(input_dim=10, condition="film")
