"""``compass.models.body_estimator``: a body's dynamic embedding fields from its velocity response."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from compass.models.body_estimator import ESTIMATED, HISTORY, estimate, to_units
from compass.sim.bodies import sample_bodies
from compass.sim.embodiments import get_embodiment
from compass.train.body_estimator import TRACKING_SLEW, TRACKING_SPAN, dataset, drive, train_estimator
from compass.train.config import EstimatorCfg


def test_a_drive_records_the_command_sent_and_the_velocity_the_limits_allow():
    carter = get_embodiment("carter")
    hist = drive(carter, 8, torch.Generator().manual_seed(0))
    assert hist.shape == (8, HISTORY, 6)
    assert hist[:, :, 0].max() > carter.limits.vx_max + 0.5  # commands reach beyond the limit
    assert hist[:, :, 3].max() <= carter.limits.vx_max * 1.05  # (tracking noise of 1 %)
    assert hist[:, :, 4].abs().max() < 0.05  # differential drive: no sideways velocity


def test_the_estimator_reads_held_out_bodies_better_than_their_mean():
    model = train_estimator(EstimatorCfg(bodies=192, drives=16, steps=1500))
    held = sample_bodies(48, seed=99)
    x, y = dataset(held, 12, seed=5)
    with torch.no_grad():
        pred = model(x).view(len(held), 12, -1).mean(1)
    truth = y.view(len(held), 12, -1)[:, 0]
    err = (pred - truth).abs().mean(0)
    base = (truth - truth.mean(0)).abs().mean(0)  # the best constant guess, a bound it must beat
    for field in ("vx_max", "vy_max", "wz_max", "command_delay_steps"):
        i = ESTIMATED.index(field)
        assert err[i] < 0.7 * base[i], (field, float(err[i]), float(base[i]))
    h1 = get_embodiment("h1")
    got = to_units(estimate(model, dataset([h1], 12, seed=7)[0]))
    assert abs(got["vx_max"] - h1.limits.vx_max) < 0.3
    slow = dataclasses.replace(h1, locomotion=dataclasses.replace(h1.locomotion, command_delay_steps=3))
    assert (
        to_units(estimate(model, dataset([slow], 12, seed=7)[0]))["command_delay_steps"]
        > got["command_delay_steps"]
    )


def test_a_tracking_drive_ramps_smoothly_and_starts_mid_motion():
    h1 = get_embodiment("h1")
    hist = drive(h1, 16, torch.Generator().manual_seed(0), tracking=True)
    assert hist.shape == (16, HISTORY, 6)
    cmd = hist[:, :, :3]
    top = torch.tensor([s[1] for s in TRACKING_SLEW])
    assert (cmd.diff(dim=1).abs() <= top + 1e-6).all()  # ramps at most its slew a step
    assert (cmd[:, 0].abs().sum(1) > 0).float().mean() > 0.8  # most windows start moving
    for axis, (lo, hi) in enumerate(TRACKING_SPAN):
        assert lo - 1e-6 <= float(cmd[..., axis].min()) and float(cmd[..., axis].max()) <= hi + 1e-6
    calib = dataset([h1], 8, seed=4)[0]
    mixed = dataset([h1], 8, seed=4, tracking_share=0.5)[0]
    torch.testing.assert_close(mixed[:4], dataset([h1], 4, seed=4)[0])  # calibration drives first
    assert not torch.equal(mixed[4:], calib[4:])


def test_tracking_drives_teach_the_estimator_what_a_policy_sends():
    """Read from smooth commands, an estimator trained on steps alone misses the delay (it read
    H1's closed-loop commands as no delay at all); one trained on both kinds reads it."""
    small = {"bodies": 96, "drives": 16, "steps": 800}
    steps_only = train_estimator(EstimatorCfg(**small, tracking_share=0.0))
    both = train_estimator(EstimatorCfg(**small, tracking_share=0.5))
    held = sample_bodies(32, seed=99)
    x, y = dataset(held, 8, seed=5, tracking_share=1.0)
    truth = y.view(len(held), 8, -1)[:, 0]
    i = ESTIMATED.index("command_delay_steps")
    errors = []
    for model in (steps_only, both):
        with torch.no_grad():
            pred = model(x).view(len(held), 8, -1).mean(1).clamp(0, 1)
        errors.append(float((pred - truth)[:, i].abs().mean()))
    assert errors[1] < 0.7 * errors[0], errors


def test_bad_estimator_config_is_refused():
    with pytest.raises(ValueError, match="bodies, drives, steps and batch_size"):
        EstimatorCfg(drives=0)
    with pytest.raises(ValueError, match="tracking_share must be in"):
        EstimatorCfg(tracking_share=1.5)


def test_a_saved_estimator_loads_back_and_its_onnx_reads_the_same(tmp_path):
    import json

    import numpy as np
    import onnxruntime as ort

    from compass.models.body_estimator import load_estimator
    from compass.train.body_estimator import save_estimator

    cfg = EstimatorCfg(bodies=6, drives=4, steps=20, hidden=(32,))
    model = train_estimator(cfg)
    folder = save_estimator(model, cfg, tmp_path / "est")
    loaded = load_estimator(folder)
    x = dataset([get_embodiment("g1")], 5, seed=3)[0]
    with torch.no_grad():
        torch.testing.assert_close(loaded(x), model(x))
        want = model(x).numpy()
    session = ort.InferenceSession(str(folder / "estimator.onnx"), providers=["CPUExecutionProvider"])
    (got,) = session.run(["features"], {"history": x.numpy()})
    np.testing.assert_allclose(got, want, atol=1e-5)
    meta = json.loads(session.get_modelmeta().custom_metadata_map["compass"])
    assert meta["kind"] == "body_estimator" and meta["features"] == list(ESTIMATED)
    ckpt = torch.load(folder / "estimator.pt", weights_only=False)
    ckpt["physical_norm"] = "body-ranges-v1"
    torch.save(ckpt, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="train it again"):
        load_estimator(tmp_path / "old.pt")
    with pytest.raises(FileNotFoundError, match="compass train estimator"):
        load_estimator(tmp_path / "none")
