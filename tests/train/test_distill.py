from __future__ import annotations

import math

import pytest
import torch
import yaml

from compass.data.specialists import SpecialistRecordCfg, load_specialist_data, record_specialist
from compass.eval.evaluate import evaluate_scene
from compass.models.generalist import (
    ONEHOT_DIM,
    PHYSICAL_DIM,
    gaussian_kl,
    nearest_trained,
    onehot_embedding,
    physical_embedding,
)
from compass.policies.closed_loop import policy_factory
from compass.policies.loading import load_generalist
from compass.sim.camera import CameraCfg
from compass.sim.embodiments import get_embodiment
from compass.train.distill import DistillCfg, train_distill
from compass.train.residual_rl import ResidualPPOCfg, train_residual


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
    assert e[0] == pytest.approx(1.5 / 2.0) and e[3] == pytest.approx(1.2 / 2.0)
    assert e[10] == 0.0  # cannot fall
    assert bool(torch.isfinite(e).all()) and float(e.abs().max()) <= 1.5
    # different robots get different embeddings, similar robots similar ones
    h1, digit, carter = (physical_embedding(get_embodiment(n)) for n in ("h1", "digit", "carter"))
    assert torch.linalg.norm(h1 - digit) < torch.linalg.norm(h1 - carter)
    trained = [get_embodiment(n) for n in ("carter", "h1", "g1", "spot")]
    assert nearest_trained(get_embodiment("digit"), trained) in ("h1", "g1")
    one = onehot_embedding("digit", ["carter", "h1"], nearest="h1")
    assert one.shape == (ONEHOT_DIM,) and one.tolist()[:2] == [0.0, 1.0]
    with pytest.raises(ValueError, match="not trained on"):
        onehot_embedding("digit", ["carter", "h1"])


@pytest.fixture(scope="module")
def specialist(tmp_path_factory, tiny_base_run):
    root = tmp_path_factory.mktemp("stage3")
    base = tiny_base_run
    cfg = ResidualPPOCfg(
        embodiment="h1",
        scene="office",
        num_envs=4,
        pool_size=1,
        steps_per_env=4,
        iterations=1,
        checkpoint_every=1,
    )
    return root, train_residual(base, root / "rl_h1", cfg, show_progress=False)


def test_record_distill_and_run_a_generalist(specialist):
    root, run = specialist
    cfg = SpecialistRecordCfg(episodes=3, num_envs=3, pool_size=1, scene="office")
    path = record_specialist(run, root / "data" / "h1.h5", cfg)
    arrays, attrs = load_specialist_data(path)
    assert attrs["embodiment"] == "h1" and int(attrs["episodes"]) == 3
    assert arrays["p_hat"].shape[1] == 32 + 2 and arrays["action"].shape[1] == 3
    assert (arrays["action_std"] > 0).all() and arrays["done"].sum() == 3
    for kind in ("physical", "onehot"):
        out = train_distill(
            root / "data",
            root / f"gen_{kind}",
            DistillCfg(embedding=kind, steps=30, batch_size=32),
            show_progress=False,
        )
        g = load_generalist(out)
        assert g.trained == ["h1"] and g.cfg.embedding == kind
        name, factory = policy_factory(str(out))
        assert name == f"generalist-{kind}"
        res, _ = evaluate_scene(
            factory,
            "digit",
            "office",
            trials=2,
            num_envs=2,
            camera=CameraCfg(32, 48),
            pool_size=1,
            show_progress=False,
        )
        assert res.trials == 2


def test_distillation_fits_the_specialist_actions(specialist):
    root, run = specialist
    record_specialist(
        run,
        root / "data2" / "h1.h5",
        SpecialistRecordCfg(episodes=3, num_envs=3, pool_size=1, scene="office"),
    )
    arrays, _ = load_specialist_data(root / "data2" / "h1.h5")
    out = train_distill(
        root / "data2", root / "gen_fit", DistillCfg(steps=300, batch_size=64, lr=3e-3), show_progress=False
    )
    g = load_generalist(out)
    p_hat = torch.from_numpy(arrays["p_hat"])
    mean, _ = g.model(p_hat, physical_embedding(get_embodiment("h1")))
    target = torch.from_numpy(arrays["action"])
    baseline = ((target - target.mean(0)) ** 2).sum(-1).mean()
    assert float(((mean - target) ** 2).sum(-1).mean()) < 0.5 * float(baseline)


def test_distill_errors(tmp_path):
    from compass.config import ConfigError

    with pytest.raises(ConfigError, match="no specialist datasets"):
        train_distill(tmp_path, tmp_path / "out", DistillCfg(steps=1))
    with pytest.raises(ValueError, match="embedding must be"):
        DistillCfg(embedding="learned")
