"""``compass.train.distill``: one generalist distilled from the specialists' datasets."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from compass.config import ConfigError
from compass.data.episodes import copy_dataset
from compass.data.specialists import load_specialist_data
from compass.eval.evaluate import evaluate_scene
from compass.models.generalist import onehot_embedding, physical_embedding
from compass.policies.closed_loop import GeneralistPolicy, policy_factory
from compass.policies.loading import load_generalist
from compass.sim.bodies import FEATURE_NORM, body_distance
from compass.sim.embodiments import get_embodiment
from compass.train.config import DistillCfg
from compass.train.distill import train_distill
from tests.conftest import TINY_CAMERA, TINY_DISTILL


@pytest.mark.parametrize("kind", ["physical", "onehot"])
def test_a_distilled_generalist_runs_on_a_robot_it_was_not_trained_on(
    kind, tiny_specialist_data, tiny_generalist_run, tmp_path
):
    if kind == TINY_DISTILL.embedding:
        out = tiny_generalist_run
    else:
        cfg = dataclasses.replace(TINY_DISTILL, embedding=kind)
        out = train_distill(tiny_specialist_data, tmp_path / f"gen_{kind}", cfg, show_progress=False)
    g = load_generalist(out)
    assert g.trained == ["h1"] and g.cfg.embedding == kind
    name, factory = policy_factory(str(out))
    assert name == f"generalist-{kind}"
    policies: list[GeneralistPolicy] = []

    def make(env):
        policies.append(factory(env))
        return policies[-1]

    _, records = evaluate_scene(
        make, "digit", "office", trials=2, num_envs=2, camera=TINY_CAMERA, pool_size=1, show_progress=False
    )
    # digit is conditioned on its own embedding (one-hot: the slot of its nearest trained robot)
    digit = get_embodiment("digit")
    expected = physical_embedding(digit) if kind == "physical" else onehot_embedding("digit", ["h1"], "h1")
    assert len(policies) == 1 and torch.equal(policies[0].embedding, expected)
    assert len(records) == 2 and all(
        sum((r["success"], r["collision"], r["fall"], r["timeout"])) == 1 for r in records
    )


@pytest.mark.parametrize("condition", ["input", "every"])
def test_distillation_fits_the_specialist_actions(condition, tiny_specialist_data, tmp_path):
    arrays, _ = load_specialist_data(tiny_specialist_data / "h1.h5")
    out = train_distill(
        tiny_specialist_data,
        tmp_path / "gen_fit",
        DistillCfg(steps=300, batch_size=64, lr=3e-3, condition=condition),
        show_progress=False,
    )
    g = load_generalist(out)
    assert g.cfg.condition == condition == g.model.cfg.condition  # the spec keeps where e enters
    p_hat = torch.from_numpy(arrays["p_hat"])
    with torch.no_grad():
        mean, _ = g.model(p_hat, physical_embedding(get_embodiment("h1")))
    target = torch.from_numpy(arrays["action"])
    baseline = ((target - target.mean(0)) ** 2).sum(-1).mean()
    assert float(((mean - target) ** 2).sum(-1).mean()) < 0.5 * float(baseline)


def test_distill_errors(tmp_path):
    with pytest.raises(ConfigError, match="no specialist datasets"):
        train_distill(tmp_path, tmp_path / "out", DistillCfg(steps=1))
    with pytest.raises(ValueError, match="embedding must be"):
        DistillCfg(embedding="learned")
    with pytest.raises(ValueError, match="embedding_noise must be >= 0"):
        DistillCfg(embedding_noise=-0.1)
    with pytest.raises(ValueError, match="physical embedding only"):
        DistillCfg(embedding="onehot", embedding_noise=0.1)


def test_embedding_noise_makes_the_generalist_less_sensitive_to_its_embedding(tiny_specialist_data, tmp_path):
    """Noise on e in training: nearby embeddings (a robot it never saw) get nearby commands."""
    arrays, _ = load_specialist_data(tiny_specialist_data / "h1.h5")
    p_hat = torch.from_numpy(arrays["p_hat"])
    e = physical_embedding(get_embodiment("h1"))
    shifts = 0.1 * torch.randn(16, e.shape[0], generator=torch.Generator().manual_seed(1))
    spread = {}
    for noise in (0.0, 0.3):
        cfg = DistillCfg(steps=300, batch_size=64, lr=3e-3, embedding_noise=noise)
        g = load_generalist(
            train_distill(tiny_specialist_data, tmp_path / f"n{noise}", cfg, show_progress=False)
        )
        with torch.no_grad():
            ref, _ = g.model(p_hat, e)
            spread[noise] = sum(float((g.model(p_hat, e + d)[0] - ref).abs().mean()) for d in shifts)
    assert spread[0.3] < 0.5 * spread[0.0], spread


def test_a_left_out_robots_data_is_absent_from_its_generalist(tiny_specialist_data, tmp_path):

    import h5py

    from compass.policies.runs import latest_checkpoint, read_meta

    data = tmp_path / "data"
    data.mkdir()
    copy_dataset(tiny_specialist_data / "h1.h5", data / "h1.h5")
    copy_dataset(tiny_specialist_data / "h1.h5", data / "g1.h5")
    with h5py.File(data / "g1.h5", "r+") as f:  # the same rows, recorded "on g1"
        f.attrs["embodiment"] = "g1"
        g1_rows = len(f["action"])
    cfg = dataclasses.replace(TINY_DISTILL, steps=5)
    both = read_meta(latest_checkpoint(train_distill(data, tmp_path / "both", cfg, show_progress=False)))
    assert both["trained"] == ["h1", "g1"] and both["rows"] == 2 * g1_rows
    out = train_distill(
        data, tmp_path / "no_h1", dataclasses.replace(cfg, exclude=("h1",)), show_progress=False
    )
    meta = read_meta(latest_checkpoint(out))
    assert meta["trained"] == ["g1"] and meta["rows"] == g1_rows and meta["config"]["exclude"] == ["h1"]
    with pytest.raises(ConfigError, match="no dataset of 'digit'"):
        train_distill(data, tmp_path / "x", dataclasses.replace(cfg, exclude=("digit",)), show_progress=False)
    with pytest.raises(ConfigError, match="every dataset is excluded"):
        train_distill(
            data, tmp_path / "y", dataclasses.replace(cfg, exclude=("h1", "g1")), show_progress=False
        )


def test_a_yaml_robot_is_left_out_by_its_file_or_its_stem(tiny_specialist_data, tmp_path):

    import h5py

    from compass.policies.runs import latest_checkpoint, read_meta
    from compass.sim.bodies import sample_bodies, save_body

    body = save_body(sample_bodies(1, seed=0)[0], tmp_path / "bodies")
    data = tmp_path / "data"
    data.mkdir()
    copy_dataset(tiny_specialist_data / "h1.h5", data / "h1.h5")
    copy_dataset(tiny_specialist_data / "h1.h5", data / "body.h5")
    with h5py.File(data / "body.h5", "r+") as f:
        f.attrs["embodiment"] = str(body)
    cfg = dataclasses.replace(TINY_DISTILL, steps=5)
    for name in (body.stem, str(body.parent / "." / body.name)):
        out = train_distill(
            data,
            tmp_path / name.replace("/", "_"),
            dataclasses.replace(cfg, exclude=(name,)),
            show_progress=False,
        )
        assert read_meta(latest_checkpoint(out))["trained"] == ["h1"]
    with pytest.raises(ConfigError, match="no dataset of 'h1.yaml'"):  # a YAML path is a file, not a name
        train_distill(
            data, tmp_path / "z", dataclasses.replace(cfg, exclude=("h1.yaml",)), show_progress=False
        )


def test_a_generalist_of_another_embedding_normalisation_is_refused(tiny_generalist_run, tmp_path):
    import json
    import shutil

    from compass.policies.runs import CheckpointError, latest_checkpoint

    old = tmp_path / "old"
    shutil.copytree(tiny_generalist_run, old, symlinks=True)
    meta_file = latest_checkpoint(old) / "meta.json"
    assert latest_checkpoint(old).resolve().is_relative_to(old.resolve())
    meta = json.loads(meta_file.read_text())
    assert meta["physical_norm"] == FEATURE_NORM
    del meta["physical_norm"]
    meta_file.write_text(json.dumps(meta))
    load_generalist(tiny_generalist_run)  # the original still loads
    with pytest.raises(CheckpointError, match="distil it again"):
        load_generalist(old)


def test_a_onehot_generalist_on_more_than_eight_bodies_gets_a_slot_each(tiny_specialist_data, tmp_path):
    import shutil

    import h5py

    from compass.policies.loading import embedding_for
    from compass.sim.bodies import sample_bodies, save_body

    bodies = sample_bodies(10, seed=3)
    files, paths = [], []
    for body in bodies[:9]:  # the tenth is never trained on
        paths.append(path := save_body(body, tmp_path / "bodies"))
        files.append(tmp_path / "data" / f"{body.name}.h5")
        files[-1].parent.mkdir(exist_ok=True)
        copy_dataset(tiny_specialist_data / "h1.h5", files[-1])
        with h5py.File(files[-1], "r+") as f:
            f.attrs["embodiment"] = str(path)
    cfg = dataclasses.replace(TINY_DISTILL, steps=5, embedding="onehot")
    out = train_distill(files, tmp_path / "gen", cfg, show_progress=False)  # a list of files
    g = load_generalist(out)
    assert sorted(g.trained) == sorted(map(str, paths)) and g.model.cfg.embedding_dim == 9
    slots = set()
    for body, path in zip(bodies[:9], paths, strict=True):
        e = embedding_for(body, "onehot", g.trained)
        assert e.shape == (9,) and float(e.sum()) == 1.0 and int(e.argmax()) == g.trained.index(str(path))
        slots.add(int(e.argmax()))
    assert slots == set(range(9))  # a slot each
    unseen = embedding_for(bodies[9], "onehot", g.trained)
    nearest = min(range(9), key=lambda k: body_distance(bodies[9], bodies[k]))
    assert int(unseen.argmax()) == g.trained.index(str(paths[nearest]))
    shutil.rmtree(tmp_path / "bodies")  # a trained body finds its slot by name, without its file
    assert int(embedding_for(bodies[4], "onehot", g.trained).argmax()) == g.trained.index(str(paths[4]))
    with torch.no_grad():
        mean, _ = g.model(torch.zeros(2, g.model.cfg.input_dim), unseen)
    assert mean.shape == (2, 3)
    with pytest.raises(ConfigError, match="no such specialist dataset"):
        train_distill([tmp_path / "missing.h5"], tmp_path / "x", cfg, show_progress=False)


def test_specialists_of_one_base_copied_elsewhere_distil_and_of_two_bases_are_refused(
    tiny_specialist_run, tiny_specialist_data, tmp_path
):
    import json
    import shutil

    import h5py
    from safetensors.torch import load_file, save_file

    from compass.policies.runs import latest_checkpoint, read_meta

    base = Path(read_meta(latest_checkpoint(tiny_specialist_run))["base"])

    def specialist_on(base_copy: Path, name: str) -> None:
        """h1's dataset again, recorded "on g1" by a copy of the specialist whose base is ``base_copy``."""
        shutil.copytree(base, base_copy)
        run = tmp_path / f"rl_{name}"
        shutil.copytree(tiny_specialist_run, run, symlinks=True)
        meta_file = latest_checkpoint(run) / "meta.json"
        meta = json.loads(meta_file.read_text())
        meta_file.write_text(json.dumps({**meta, "base": str(base_copy)}))
        copy_dataset(tiny_specialist_data / "h1.h5", tmp_path / name / "g1.h5")
        with h5py.File(tmp_path / name / "g1.h5", "r+") as f:
            f.attrs["embodiment"], f.attrs["specialist"] = "g1", str(run)

    cfg = dataclasses.replace(TINY_DISTILL, steps=5)
    for name in ("same", "other"):
        (tmp_path / name).mkdir()
        copy_dataset(tiny_specialist_data / "h1.h5", tmp_path / name / "h1.h5")
    specialist_on(tmp_path / "base_copy" / base.name, "same")  # the same weights, another folder
    out = train_distill(tmp_path / "same", tmp_path / "gen", cfg, show_progress=False)
    assert read_meta(latest_checkpoint(out))["trained"] == ["h1", "g1"]
    other = tmp_path / "base_other" / base.name
    specialist_on(other, "other")
    weights = load_file(other / "model.safetensors")
    save_file({k: v + 1 for k, v in weights.items()}, other / "model.safetensors")  # other weights
    with pytest.raises(ConfigError, match="different base policies"):
        train_distill(tmp_path / "other", tmp_path / "gen2", cfg, show_progress=False)
