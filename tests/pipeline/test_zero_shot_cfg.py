"""The zero-shot stage's configs: what each left-out generalist is trained with, and which cells it evaluates."""

from __future__ import annotations

from dataclasses import replace

import pytest

from compass.config import ConfigError
from compass.pipeline.zero_shot import distill_cfg, generalists
from compass.presets import ZeroShotCfg, get_preset


def test_each_generalist_leaves_its_robot_out_and_only_physical_ones_get_embedding_noise():
    base = get_preset("standard")
    cfg = replace(base, zero_shot=True, zero_shot_cfg=replace(base.zero_shot_cfg, embedding_noise=0.05))
    todo = generalists(cfg)
    assert {g.kind for g in todo} == {"physical", "onehot"}
    for g in todo:
        d = distill_cfg(cfg, g)
        assert d.embedding == g.kind and d.seed == g.seed
        assert d.exclude == (() if g.robot == "digit" else (g.robot,))
        assert d.embedding_noise == (0.05 if g.kind == "physical" else 0.0)
    off = replace(base, zero_shot_cfg=replace(base.zero_shot_cfg, embedding_noise=0.0))
    assert all(distill_cfg(off, g).embedding_noise == 0.0 for g in generalists(off))


def test_a_negative_embedding_noise_is_refused():
    with pytest.raises(ConfigError, match="embedding_noise"):
        ZeroShotCfg(embedding_noise=-0.1)


def test_the_shared_policy_is_evaluated_only_when_there_are_bodies_to_train_it(tmp_path):
    """``body_policy="shared"`` with body counts of 0 only: no shared policy, so no cells of it."""
    from compass.jobs import Workers
    from compass.pipeline.zero_shot import _body_data_jobs, _cells, _Clock, body_files, shared_folder

    base = get_preset("quick")
    for bodies, expected in (((0, 1), 1), ((0,), 0)):
        zs = replace(base.zero_shot_cfg, body_policy="shared", bodies=bodies)
        cfg = replace(base, zero_shot=True, zero_shot_cfg=zs)
        shared = [c for c in _cells(cfg, tmp_path) if c.policy_dir == shared_folder(tmp_path)]
        assert len(shared) == expected * len({*cfg.rl_embodiments, "digit"}), bodies
        if not expected:  # and no policy is trained for the bodies there are none of
            _body_data_jobs(cfg, tmp_path, body_files(cfg, tmp_path), _Clock(tmp_path / "t.json"), Workers())
            assert not (tmp_path / "zero_shot" / "rl").exists()


def test_a_new_estimator_drops_cells_an_earlier_one_read_and_another_config_is_refused(tmp_path):
    import torch

    from compass.pipeline.zero_shot import _estimator, estimator_folder, on_estimate

    base = get_preset("quick")
    cfg = replace(base, zero_shot=True)
    stale = [g.result(tmp_path, estimated=True) for g in on_estimate(cfg)]
    assert stale
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("{}")
        path.with_suffix(".csv").write_text("")
    assert _estimator(cfg, tmp_path)  # trained: the cells of the deleted one are gone
    assert not any(p.exists() or p.with_suffix(".csv").exists() for p in stale)
    assert not _estimator(cfg, tmp_path)  # the same config: kept
    est = replace(cfg.zero_shot_cfg.estimator, tracking_share=0.0)
    other = replace(cfg, zero_shot_cfg=replace(cfg.zero_shot_cfg, estimator=est))
    with pytest.raises(ConfigError, match="tracking_share"):
        _estimator(other, tmp_path)
    ckpt = next(estimator_folder(tmp_path).glob("*.pt"))  # one saved before tracking drives existed
    saved = torch.load(ckpt, weights_only=True)
    saved["cfg"] = {k: v for k, v in saved["cfg"].items() if k != "tracking_share"}
    torch.save(saved, ckpt)
    assert not _estimator(other, tmp_path)  # read as calibration drives only
