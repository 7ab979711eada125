"""``compass.policies.runs``: checkpoints of a run folder."""

from __future__ import annotations

import dataclasses

import torch

from compass.models.world_model import BaseNavigator
from compass.policies.loading import load_base_policy
from compass.policies.runs import latest_checkpoint, load_checkpoint, save_checkpoint
from compass.train.config import ILCfg
from compass.train.il import sequence_losses
from tests.conftest import TINY, tiny_batch


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(1)
    model = BaseNavigator(TINY)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    cfg = ILCfg(model=TINY, seq_len=4)
    batch = tiny_batch()
    sequence_losses(model, batch, cfg)["total"].backward()
    opt.step()
    save_checkpoint(tmp_path, 1, model, opt, {"kind": "base", "config": dataclasses.asdict(cfg)})
    clone = BaseNavigator(TINY)
    opt2 = torch.optim.AdamW(clone.parameters(), lr=1e-3)
    meta, _ = load_checkpoint(latest_checkpoint(tmp_path), clone, opt2)
    assert meta["step"] == 1
    model.eval(), clone.eval()
    s = model.initial_state(3)
    args = (
        batch["rgb"][:, 0],
        batch["speed"][:, 0],
        batch["route"][:, 0],
        batch["route_mask"][:, 0],
        batch["prev_action"][:, 0],
    )
    assert torch.equal(model.step(s, *args).action, clone.step(s, *args).action)
    sa, sb = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k]["exp_avg"], sb[k]["exp_avg"]) and torch.equal(sa[k]["step"], sb[k]["step"])
    loaded = load_base_policy(tmp_path)
    assert torch.equal(loaded.step(s, *args).action, model.step(s, *args).action)
